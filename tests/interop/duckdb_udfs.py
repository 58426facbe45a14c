"""binast's SQL functions for DuckDB, so that the catalog's questions run there unchanged but
for one rewrite: `fisher_p(p)`, binast's aggregate (Fisher's combined p of a group's non-null
p-values, each floored at 1e-300), becomes fisher_q(count(p), -sum(ln p)) with the macro
Q(n, x) = e^-x sum_{k<n} x^k / k!, the regularised upper incomplete gamma function for whole n
(native DuckDB, no Python UDF). Used by tests/interop/check_tables.py and
benches/reference/sql_bench.py."""
import re

FISHER_Q = """CREATE MACRO fisher_q(n, x) AS CASE WHEN n = 0 THEN NULL WHEN x = 0 THEN 1.0
    ELSE list_sum(list_transform(range(n), lambda k: exp(k * ln(x) - x - lgamma(k + 1)))) END"""


def add_functions(con):
    """Creates the macros on a DuckDB connection."""
    con.execute(FISHER_Q)


def rewrite(sql):
    """A catalog question with binast's aggregates written for DuckDB."""
    return re.sub(r"fisher_p\(([^()]*)\)",
                  r"fisher_q(count(\1), sum(-ln(greatest(least(\1, 1.0), 1e-300))))", sql)
