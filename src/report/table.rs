//! Query results as text: cells, CSV, Markdown and HTML tables, and typed column access.

use datafusion::arrow::array::{Array, AsArray, RecordBatch};
use datafusion::arrow::datatypes::{DataType, Float64Type};
use datafusion::arrow::util::display::array_value_to_string;

/// A cell as text: floats to 4 significant decimals, NULL as empty.
pub fn cell(a: &dyn Array, i: usize) -> String {
    if a.is_null(i) {
        return String::new();
    }
    match a.data_type() {
        DataType::Float64 => {
            let v = a.as_primitive::<Float64Type>().value(i);
            if v.is_finite() && v != 0.0 && (v.abs() >= 1e5 || v.abs() < 1e-3) {
                format!("{v:.3e}")
            } else {
                format!("{v:.4}")
                    .trim_end_matches('0')
                    .trim_end_matches('.')
                    .to_string()
            }
        }
        _ => array_value_to_string(a, i).unwrap_or_default(),
    }
}

/// Header and rows of the batches as text.
pub fn rows(batches: &[RecordBatch]) -> (Vec<String>, Vec<Vec<String>>) {
    let header = batches
        .first()
        .map(|b| {
            b.schema()
                .fields()
                .iter()
                .map(|f| f.name().clone())
                .collect()
        })
        .unwrap_or_default();
    let mut out = Vec::new();
    for b in batches {
        for i in 0..b.num_rows() {
            out.push(b.columns().iter().map(|c| cell(c.as_ref(), i)).collect());
        }
    }
    (header, out)
}

/// A Markdown table.
pub fn markdown(header: &[String], rows: &[Vec<String>]) -> String {
    // A `|` inside a cell would end it.
    let line = |cells: &[String]| {
        let cells: Vec<String> = cells.iter().map(|c| c.replace('|', "\\|")).collect();
        format!("| {} |\n", cells.join(" | "))
    };
    let mut s = line(header) + &format!("|{}\n", "---|".repeat(header.len()));
    for r in rows {
        s.push_str(&line(r));
    }
    s
}

/// HTML-escapes text.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// An HTML table (`sortable`: the report's script sorts it by a click on a column), in a box
/// that scrolls sideways when the table is wider than the page; columns whose cells are not
/// numbers are left-aligned.
pub fn html(header: &[String], rows: &[Vec<String>]) -> String {
    let numeric: Vec<bool> = (0..header.len())
        .map(|c| {
            rows.iter()
                .all(|r| r[c].is_empty() || r[c].parse::<f64>().is_ok())
        })
        .collect();
    let cls = |c: usize| if numeric[c] { "" } else { " class=\"l\"" };
    let mut s = String::from("<div class=\"scroll\"><table class=\"sortable\"><tr>");
    for (c, h) in header.iter().enumerate() {
        s.push_str(&format!("<th{}>{}</th>", cls(c), esc(h)));
    }
    s.push_str("</tr>");
    for r in rows {
        s.push_str("<tr>");
        for (c, v) in r.iter().enumerate() {
            s.push_str(&format!("<td{}>{}</td>", cls(c), esc(v)));
        }
        s.push_str("</tr>");
    }
    s.push_str("</table></div>");
    s
}

/// CSV text of the rows (RFC 4180 quoting).
pub fn csv(header: &[String], rows: &[Vec<String>]) -> String {
    let q = |v: &String| {
        if v.contains([',', '"', '\n']) {
            format!("\"{}\"", v.replace('"', "\"\""))
        } else {
            v.clone()
        }
    };
    let mut s = header.iter().map(q).collect::<Vec<_>>().join(",") + "\n";
    for r in rows {
        s.push_str(&(r.iter().map(q).collect::<Vec<_>>().join(",") + "\n"));
    }
    s
}

/// A Float64 column by name (None where null or absent).
pub fn f64s(batches: &[RecordBatch], name: &str) -> Vec<Option<f64>> {
    let mut out = Vec::new();
    for b in batches {
        match b.column_by_name(name) {
            Some(c) if c.data_type() == &DataType::Float64 => {
                let a = c.as_primitive::<Float64Type>();
                out.extend((0..a.len()).map(|i| (!a.is_null(i)).then(|| a.value(i))));
            }
            Some(c) => out.extend((0..c.len()).map(|i| cell(c.as_ref(), i).parse().ok())),
            None => out.extend(std::iter::repeat_n(None, b.num_rows())),
        }
    }
    out
}

/// An integer column by name (None where null or absent; other integer types are cast).
pub fn i64s(batches: &[RecordBatch], name: &str) -> Vec<Option<i64>> {
    let mut out = Vec::new();
    for b in batches {
        match b
            .column_by_name(name)
            .and_then(|c| datafusion::arrow::compute::cast(c, &DataType::Int64).ok())
        {
            Some(c) => {
                let a = c.as_primitive::<datafusion::arrow::datatypes::Int64Type>();
                out.extend((0..a.len()).map(|i| (!a.is_null(i)).then(|| a.value(i))));
            }
            None => out.extend(std::iter::repeat_n(None, b.num_rows())),
        }
    }
    out
}

/// A Boolean column by name (None where null or absent).
pub fn bools(batches: &[RecordBatch], name: &str) -> Vec<Option<bool>> {
    let mut out = Vec::new();
    for b in batches {
        match b
            .column_by_name(name)
            .and_then(|c| c.as_boolean_opt().cloned())
        {
            Some(a) => out.extend((0..a.len()).map(|i| (!a.is_null(i)).then(|| a.value(i)))),
            None => out.extend(std::iter::repeat_n(None, b.num_rows())),
        }
    }
    out
}

/// A column as text by name.
pub fn strs(batches: &[RecordBatch], name: &str) -> Vec<String> {
    let mut out = Vec::new();
    for b in batches {
        match b.column_by_name(name) {
            Some(c) => out.extend((0..c.len()).map(|i| cell(c.as_ref(), i))),
            None => out.extend(std::iter::repeat_n(String::new(), b.num_rows())),
        }
    }
    out
}

/// A List<Float64> column by name.
pub fn lists(batches: &[RecordBatch], name: &str) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    for b in batches {
        let Some(c) = b.column_by_name(name) else {
            continue;
        };
        let Some(l) = c.as_list_opt::<i32>() else {
            continue;
        };
        for i in 0..l.len() {
            if l.is_null(i) {
                out.push(Vec::new());
                continue;
            }
            let v = l.value(i);
            let f = v.as_primitive::<Float64Type>();
            out.push(
                (0..f.len())
                    .map(|k| if f.is_null(k) { f64::NAN } else { f.value(k) })
                    .collect(),
            );
        }
    }
    out
}
