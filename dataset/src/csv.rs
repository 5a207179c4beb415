//! The dataset's CSV files: a header row, columns found by name (with the names other tools
//! use for them), comma-separated values, `#` comments and blank lines skipped. Every value is
//! checked where it is read, so an error names the file, the line and the column.

use crate::DatasetError;
use std::path::{Path, PathBuf};

/// A CSV file read into its header and rows, each row with its 1-based line number.
pub struct Table {
    pub path: PathBuf,
    header: Vec<String>,
    rows: Vec<(usize, Vec<String>)>,
}

/// A column found by one of its names.
#[derive(Debug, Clone, Copy)]
pub struct Column {
    index: usize,
    name: &'static str,
}

impl Table {
    /// Reads `path`; `what` says in a few words what the file is for (shown when it is
    /// unreadable or empty).
    pub fn read(path: &Path, what: &str) -> Result<Table, DatasetError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| DatasetError::unreadable(path, e, &format!("it should hold {what}")))?;
        // A spreadsheet's "CSV UTF-8" starts with a byte-order mark.
        let text = text.strip_prefix('\u{feff}').unwrap_or(&text);
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let Some((_, head)) = lines.next() else {
            return Err(DatasetError::new(
                path,
                "empty file",
                format!("write a header row and one row per entry ({what})"),
            ));
        };
        let header: Vec<String> = split(head).into_iter().map(|s| s.to_string()).collect();
        let width = header.len();
        let mut rows = Vec::new();
        for (line, l) in lines {
            let fields: Vec<String> = split(l).into_iter().map(|s| s.to_string()).collect();
            if fields.len() != width {
                return Err(DatasetError::new(
                    path,
                    format!("{} fields, the header has {width}", fields.len()),
                    format!("give every row the header's columns: {}", header.join(",")),
                )
                .at_line(line));
            }
            rows.push((line, fields));
        }
        if rows.is_empty() {
            return Err(DatasetError::new(
                path,
                "a header and no rows",
                format!("add one row per entry ({what}) or remove the file"),
            ));
        }
        Ok(Table {
            path: path.to_path_buf(),
            header,
            rows,
        })
    }

    /// The column called by any of `names` (case-insensitive), if the header has one.
    pub fn column(&self, names: &[&'static str]) -> Option<Column> {
        names.iter().find_map(|n| {
            self.header
                .iter()
                .position(|h| h.eq_ignore_ascii_case(n))
                .map(|index| Column { index, name: n })
        })
    }

    /// The column called by any of `names`, or an error saying which header it needs.
    pub fn require(&self, names: &[&'static str]) -> Result<Column, DatasetError> {
        self.column(names).ok_or_else(|| {
            DatasetError::new(
                &self.path,
                format!(
                    "no column `{}` in the header ({})",
                    names[0],
                    self.header.join(",")
                ),
                format!(
                    "add it to the header row (accepted names: {})",
                    names.join(", ")
                ),
            )
            .at_line(1)
        })
    }

    pub fn rows(&self) -> impl Iterator<Item = Row<'_>> {
        self.rows.iter().map(move |(line, fields)| Row {
            table: self,
            line: *line,
            fields,
        })
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
}

fn split(line: &str) -> Vec<&str> {
    line.split(',').map(str::trim).collect()
}

/// One row of a [`Table`].
pub struct Row<'a> {
    table: &'a Table,
    pub line: usize,
    fields: &'a [String],
}

impl Row<'_> {
    /// An error at this row and column.
    pub fn error(
        &self,
        c: Column,
        what: impl Into<String>,
        fix: impl Into<String>,
    ) -> DatasetError {
        DatasetError::new(&self.table.path, what, fix)
            .at_line(self.line)
            .in_column(c.name)
    }

    /// A non-empty text value.
    pub fn text(&self, c: Column) -> Result<&str, DatasetError> {
        let v = self.fields[c.index].as_str();
        if v.is_empty() {
            return Err(self.error(c, "empty value", "fill it in or remove the row"));
        }
        Ok(v)
    }

    /// A finite number.
    pub fn finite(&self, c: Column) -> Result<f64, DatasetError> {
        let v = self.text(c)?;
        match v.parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            Ok(_) => Err(self.error(
                c,
                format!("`{v}` is not a finite number"),
                "give a measured value or remove the row",
            )),
            Err(_) => Err(self.error(
                c,
                format!("`{v}` is not a number"),
                "write a decimal number with a `.` (no units, no thousands separators)",
            )),
        }
    }

    /// A stated accuracy: a finite number greater than zero, or `None` where the file has no
    /// such column or the cell is empty.
    pub fn accuracy(&self, c: Option<Column>) -> Result<Option<f64>, DatasetError> {
        let Some(c) = c.filter(|c| !self.fields[c.index].is_empty()) else {
            return Ok(None);
        };
        let x = self.finite(c)?;
        if x <= 0.0 {
            return Err(self.error(
                c,
                format!("`{x}` is not a positive accuracy"),
                "state the one-sigma accuracy in metres (> 0), or leave the cell empty if unknown",
            ));
        }
        Ok(Some(x))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(text: &str) -> Result<Table, DatasetError> {
        let dir = std::env::temp_dir().join(format!("dataset-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(format!(
            "{:x}.csv",
            text.len() * 7919 + text.bytes().map(|b| b as usize).sum::<usize>()
        ));
        std::fs::write(&p, text).unwrap();
        Table::read(&p, "a test")
    }

    #[test]
    fn columns_are_found_by_name_in_any_order_and_case() {
        let t = table("Z_M,image, x_m ,y_m\n3,a.png,1,2\n\n# note\n6,b.png,4,5\n").unwrap();
        let x = t.require(&["x_m", "x"]).unwrap();
        let z = t.require(&["z_m"]).unwrap();
        let rows: Vec<_> = t.rows().collect();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].line, 5);
        assert_eq!(rows[1].finite(x).unwrap(), 4.0);
        assert_eq!(rows[0].finite(z).unwrap(), 3.0);
    }

    #[test]
    fn every_bad_value_names_its_line_and_column() {
        let t = table("image,x_m\na.png,NaN\nb.png,1,0\n");
        let e = t.err().unwrap().to_string();
        assert!(e.contains(":3:") && e.contains("header has 2"), "{e}");
        let t = table("image,x_m\na.png,NaN\nb.png,abc\nc.png,\n").unwrap();
        let x = t.require(&["x_m"]).unwrap();
        let errs: Vec<String> = t
            .rows()
            .map(|r| r.finite(x).unwrap_err().to_string())
            .collect();
        assert!(
            errs[0].contains(":2, column `x_m`: `NaN` is not a finite number"),
            "{}",
            errs[0]
        );
        assert!(
            errs[1].contains(":3, column `x_m`: `abc` is not a number"),
            "{}",
            errs[1]
        );
        assert!(
            errs[2].contains(":4, column `x_m`: empty value"),
            "{}",
            errs[2]
        );
        let e = t.require(&["z_m", "z"]).unwrap_err().to_string();
        assert!(e.contains("no column `z_m`") && e.contains("z_m, z"), "{e}");
    }
}
