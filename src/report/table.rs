//! Plain-text tables for the terminal: the one place where reports are laid out.

use std::fmt::Write;

/// A table of strings with a header row; columns are padded to their widest cell, text
/// left-aligned and numbers right-aligned.
#[derive(Debug, Clone, Default)]
pub struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these column headings.
    pub fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Self {
        Self { header: header.into_iter().map(Into::into).collect(), rows: Vec::new() }
    }

    /// Append a row (cells beyond the header are ignored, missing ones are blank).
    pub fn row<S: Into<String>>(&mut self, cells: impl IntoIterator<Item = S>) {
        self.rows.push(cells.into_iter().map(Into::into).collect());
    }

    /// The laid-out table, one line per row, with a rule under the header.
    pub fn render(&self) -> String {
        let n = self.header.len();
        let cell = |row: &Vec<String>, i: usize| row.get(i).cloned().unwrap_or_default();
        let widths: Vec<usize> = (0..n)
            .map(|i| self.rows.iter().map(|r| cell(r, i).chars().count()).chain([self.header[i].chars().count()]).max().unwrap_or(0))
            .collect();
        let numeric = |s: &str| s.parse::<f64>().is_ok() || s.ends_with('%') && s.trim_end_matches('%').parse::<f64>().is_ok();
        let mut out = String::new();
        let line = |out: &mut String, row: &Vec<String>| {
            let cells: Vec<String> = (0..n)
                .map(|i| {
                    let c = cell(row, i);
                    let pad = widths[i] - c.chars().count();
                    if numeric(&c) { format!("{}{c}", " ".repeat(pad)) } else { format!("{c}{}", " ".repeat(pad)) }
                })
                .collect();
            let _ = writeln!(out, "{}", cells.join("  ").trim_end());
        };
        line(&mut out, &self.header);
        let _ = writeln!(out, "{}", widths.iter().map(|w| "-".repeat(*w)).collect::<Vec<_>>().join("  "));
        for r in &self.rows {
            line(&mut out, r);
        }
        out
    }
}

/// A number with `digits` significant figures, without exponent for ordinary magnitudes.
pub fn sig(value: f64, digits: usize) -> String {
    if value == 0.0 || !value.is_finite() {
        return format!("{value}");
    }
    let magnitude = value.abs().log10().floor() as i32;
    let decimals = (digits as i32 - 1 - magnitude).max(0) as usize;
    format!("{value:.decimals$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_align_and_numbers_go_right() {
        let mut t = Table::new(["name", "value"]);
        t.row(["a", "1.5"]);
        t.row(["longer", "10"]);
        let s = t.render();
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines[0], "name    value");
        assert_eq!(lines[2], "a         1.5");
        assert_eq!(lines[3], "longer     10");
    }

    #[test]
    fn significant_figures() {
        assert_eq!(sig(137.1234, 3), "137");
        assert_eq!(sig(0.117_66, 3), "0.118");
        assert_eq!(sig(14_000.0, 3), "14000");
    }
}
