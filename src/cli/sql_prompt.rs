//! `binast sql --data DIR` with no query: an interactive prompt over the folder's session,
//! after DuckDB's command-line shell. Statements end with `;` and may span lines; dot
//! commands inspect the session; line editing and history (in `~/.binast_history`) come
//! from rustyline. When standard input is not a terminal the same input is read from it
//! without prompts, so a script can be piped in (`binast sql --data DIR < session.sql`).
//! A failing statement prints its error and the prompt goes on; read from a pipe, the
//! command then exits non-zero at the end ("1 of 3 statements failed"), so a script's
//! failure reaches the shell, as sqlite3's and DuckDB's shells do.

use std::io::{BufRead, IsTerminal, Write};

use binast::query::{QueryCatalog, Session};

const HELP: &str = "\
Statements end with ';' and may span several lines. Commands:
  .tables              tables and the catalog's shared views
  .schema [NAME]       columns of NAME (type, unit, description), or of every table
  .catalog             the catalog's questions
  .run NAME            run a catalog question
  .format FORMAT       table | csv | json | markdown
  .timer on|off        print each statement's time
  .help                this text
  .quit, .exit         leave (so does end of input)";

/// What the prompt keeps between statements.
struct Prompt<'a> {
    session: &'a Session,
    catalog: &'a QueryCatalog,
    rt: &'a tokio::runtime::Runtime,
    format: String,
    timer: bool,
    /// Statements run (SQL and `.run`; a failed dot command counts as one), and how many
    /// of them failed.
    run: usize,
    failed: usize,
}

/// Whether a statement ends the session.
enum Next {
    Go,
    Quit,
}

/// Runs the prompt until `.quit` or end of input.
pub fn run(
    session: &Session,
    catalog: &QueryCatalog,
    rt: &tokio::runtime::Runtime,
    format: &str,
) -> anyhow::Result<()> {
    let mut p = Prompt {
        session,
        catalog,
        rt,
        format: format.to_string(),
        timer: false,
        run: 0,
        failed: 0,
    };
    if std::io::stdin().is_terminal() {
        interactive(&mut p)
    } else {
        let mut buffer = String::new();
        for line in std::io::stdin().lock().lines() {
            if let Next::Quit = p.feed(&mut buffer, &line?) {
                return p.outcome();
            }
        }
        p.finish(&buffer);
        p.outcome()
    }
}

/// The terminal loop: rustyline for editing and history.
fn interactive(p: &mut Prompt) -> anyhow::Result<()> {
    use rustyline::error::ReadlineError;
    let config = rustyline::Config::builder()
        .auto_add_history(true)
        .max_history_size(10_000)?
        .build();
    let mut rl = rustyline::DefaultEditor::with_config(config)?;
    let history =
        std::env::var_os("HOME").map(|h| std::path::Path::new(&h).join(".binast_history"));
    if let Some(h) = &history {
        let _ = rl.load_history(h);
    }
    println!(
        "binast sql: {} tables, {} views; .help for commands, statements end with ';'",
        p.session.tables.len(),
        p.session.views.len()
    );
    let mut buffer = String::new();
    loop {
        let prompt = if buffer.is_empty() {
            "binast> "
        } else {
            "   ...> "
        };
        match rl.readline(prompt) {
            Ok(line) => {
                if let Next::Quit = p.feed(&mut buffer, &line) {
                    break;
                }
            }
            // Ctrl-C drops the statement being typed, as in DuckDB's shell.
            Err(ReadlineError::Interrupted) => buffer.clear(),
            Err(ReadlineError::Eof) => {
                p.finish(&buffer);
                break;
            }
            Err(e) => return Err(e.into()),
        }
    }
    if let Some(h) = &history {
        let _ = rl.save_history(h);
    }
    Ok(())
}

impl Prompt<'_> {
    /// A piped session's exit: an error naming how many statements failed, if any did.
    fn outcome(&self) -> anyhow::Result<()> {
        if self.failed > 0 {
            anyhow::bail!("{} of {} statements failed", self.failed, self.run);
        }
        Ok(())
    }

    /// Counts one statement or command and whether it succeeded.
    fn tally(&mut self, ok: bool) {
        self.run += 1;
        self.failed += usize::from(!ok);
    }

    /// Takes one input line: a dot command (outside a statement) runs at once; SQL gathers
    /// in `buffer` until a line ends with `;`.
    fn feed(&mut self, buffer: &mut String, line: &str) -> Next {
        let trimmed = line.trim();
        if buffer.is_empty() && trimmed.starts_with('.') {
            return self.command(trimmed);
        }
        if buffer.is_empty() && trimmed.is_empty() {
            return Next::Go;
        }
        buffer.push_str(line);
        buffer.push('\n');
        if ends_statement(line) {
            let sql = std::mem::take(buffer);
            self.statement(&sql);
        }
        Next::Go
    }

    /// End of input with a statement not closed by `;`: run it anyway.
    fn finish(&mut self, buffer: &str) {
        if !buffer.trim().is_empty() {
            self.statement(buffer);
        }
    }

    fn command(&mut self, line: &str) -> Next {
        let mut words = line.split_whitespace();
        let cmd = words.next().unwrap_or("");
        let arg = words.next();
        match (cmd, arg) {
            (".quit" | ".exit", _) => return Next::Quit,
            (".help", _) => println!("{HELP}"),
            (".tables", _) => {
                println!("tables: {}", self.session.tables.join(", "));
                println!("views:  {}", self.session.views.join(", "));
            }
            (".schema", name) => self.schema(name),
            (".catalog", _) => {
                for q in &self.catalog.queries {
                    println!("{:28} {}", q.name, q.purpose);
                }
            }
            (".run", Some(name)) => match self.catalog.get(name) {
                Some(q) => {
                    let sql = q.sql.clone();
                    self.statement(&sql);
                }
                None => {
                    eprintln!("no question `{name}` in the catalog (.catalog lists them)");
                    self.tally(false);
                }
            },
            (".format", Some(f @ ("table" | "csv" | "json" | "markdown"))) => {
                self.format = f.to_string()
            }
            (".timer", Some(v @ ("on" | "off"))) => self.timer = v == "on",
            _ => {
                eprintln!("unknown or incomplete command `{line}` (.help lists them)");
                self.tally(false);
            }
        }
        Next::Go
    }

    fn schema(&mut self, name: Option<&str>) {
        let names: Vec<String> = match name {
            Some(n) => vec![n.to_ascii_lowercase()],
            None => self.session.tables.clone(),
        };
        for n in names {
            match self.rt.block_on(self.session.columns(&n)) {
                Ok(cols) => {
                    println!("{n}:");
                    for c in cols {
                        let unit = if c.unit.is_empty() {
                            String::new()
                        } else {
                            format!(" [{}]", c.unit)
                        };
                        println!("  {:24} {:24}{unit} {}", c.name, c.data_type, c.description);
                    }
                }
                Err(e) => {
                    eprintln!("{e}");
                    self.tally(false);
                }
            }
        }
    }

    fn statement(&mut self, sql: &str) {
        let t0 = std::time::Instant::now();
        let ok = match self.rt.block_on(self.session.run(sql)) {
            Ok(batches) => match super::sql_cmd::render(&batches, &self.format) {
                Ok(bytes) => {
                    let _ = std::io::stdout().write_all(&bytes);
                    true
                }
                Err(e) => {
                    eprintln!("{e:#}");
                    false
                }
            },
            Err(e) => {
                eprintln!("{e}");
                false
            }
        };
        self.tally(ok);
        if self.timer {
            println!("time: {:.1} ms", t0.elapsed().as_secs_f64() * 1e3);
        }
    }
}

/// Whether `line` closes a statement: its last character outside a `--` comment is `;`.
/// (A `--` inside a string literal is taken for a comment; split such a line.)
fn ends_statement(line: &str) -> bool {
    let code = line.find("--").map_or(line, |i| &line[..i]);
    code.trim_end().ends_with(';')
}

#[cfg(test)]
mod tests {
    use super::ends_statement;

    #[test]
    fn a_statement_ends_at_a_semicolon_outside_a_comment() {
        assert!(ends_statement("SELECT 1;"));
        assert!(ends_statement("FROM images;  -- the end"));
        assert!(!ends_statement("SELECT 1 -- no end;"));
        assert!(!ends_statement("SELECT count(*)"));
    }
}
