//! The text header of a PCD file (PCL's format, v0.5–v0.7) and the layout it promises.

use crate::io::FormatError;

/// How the point data after the header is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// One text line per point.
    Ascii,
    /// Packed little-endian records, point after point.
    Binary,
    /// LZF-compressed, field after field (`u32` compressed size, `u32` raw size, stream).
    BinaryCompressed,
}

/// The kind of a scalar field (`TYPE I`, `U` or `F`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Signed integer.
    Int,
    /// Unsigned integer.
    Uint,
    /// IEEE float.
    Float,
}

/// One field of the header: name, element size in bytes, kind and element count.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Field {
    /// Field name (`x`, `intensity`, `_` for padding, ...).
    pub name: String,
    /// Bytes per element: 1, 2, 4 or 8.
    pub size: usize,
    /// Integer, unsigned or float.
    pub kind: Kind,
    /// Elements per point.
    pub count: usize,
}

/// A parsed and checked PCD header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    /// The fields in file order.
    pub fields: Vec<Field>,
    /// Number of points (`POINTS`, checked to equal `WIDTH · HEIGHT`).
    pub points: usize,
    /// The data encoding.
    pub encoding: Encoding,
    /// Byte offset of the data (just after the `DATA` line).
    pub data_start: usize,
}

/// Longest header accepted before deciding the file is not a PCD.
const MAX_HEADER_BYTES: usize = 1 << 20;

#[derive(Default)]
struct Raw {
    fields: Option<Vec<String>>,
    size: Option<Vec<usize>>,
    kind: Option<Vec<Kind>>,
    count: Option<Vec<usize>>,
    width: Option<usize>,
    height: Option<usize>,
    points: Option<usize>,
}

impl Header {
    /// Parses the header at the start of `bytes`.
    pub fn parse(bytes: &[u8]) -> Result<Self, FormatError> {
        let mut raw = Raw::default();
        let mut pos = 0;
        let mut line_no = 0;
        while pos < bytes.len().min(MAX_HEADER_BYTES) {
            let end = bytes[pos..]
                .iter()
                .position(|&b| b == b'\n')
                .map_or(bytes.len(), |k| pos + k);
            line_no += 1;
            let bad = |reason: String| FormatError::BadLine {
                line: line_no,
                reason,
            };
            let line = std::str::from_utf8(&bytes[pos..end])
                .map_err(|_| bad("not text: this is not a PCD header".into()))?;
            pos = (end + 1).min(bytes.len());
            let mut tokens = line.split_whitespace();
            let Some(key) = tokens.next() else { continue };
            if key.starts_with('#') {
                continue;
            }
            let values: Vec<&str> = tokens.collect();
            if key.eq_ignore_ascii_case("DATA") {
                let encoding = parse_encoding(&values).map_err(bad)?;
                return raw.finish(encoding, pos);
            }
            raw.set(key, &values).map_err(bad)?;
        }
        Err(FormatError::Inconsistent(
            "no DATA line: not a PCD file, or the header is cut off".into(),
        ))
    }

    /// Bytes of one point record (sum of `SIZE · COUNT`).
    pub fn point_size(&self) -> usize {
        self.fields.iter().map(|f| f.size * f.count).sum()
    }

    /// The field called `name`, with its byte offset in a record and its first value column.
    pub fn find(&self, name: &str) -> Option<(&Field, usize, usize)> {
        let (mut offset, mut column) = (0, 0);
        for field in &self.fields {
            if field.name == name {
                return Some((field, offset, column));
            }
            offset += field.size * field.count;
            column += field.count;
        }
        None
    }

    /// Values per point (sum of `COUNT`), the token count of an ascii line.
    pub fn values_per_point(&self) -> usize {
        self.fields.iter().map(|f| f.count).sum()
    }
}

impl Raw {
    fn set(&mut self, key: &str, values: &[&str]) -> Result<(), String> {
        match key.to_ascii_uppercase().as_str() {
            "VERSION" => {}
            "FIELDS" | "COLUMNS" => {
                self.fields = Some(values.iter().map(|s| s.to_string()).collect())
            }
            "SIZE" => self.size = Some(numbers(key, values)?),
            "TYPE" => {
                self.kind = Some(
                    values
                        .iter()
                        .map(|v| parse_kind(v))
                        .collect::<Result<_, _>>()?,
                )
            }
            "COUNT" => self.count = Some(numbers(key, values)?),
            "WIDTH" => self.width = Some(single(key, values)?),
            "HEIGHT" => self.height = Some(single(key, values)?),
            "POINTS" => self.points = Some(single(key, values)?),
            "VIEWPOINT" => check_viewpoint(values)?,
            _ => {
                return Err(format!(
                    "unknown header key `{key}`: this is not a PCD header"
                ));
            }
        }
        Ok(())
    }

    fn finish(self, encoding: Encoding, data_start: usize) -> Result<Header, FormatError> {
        let missing = |key: &str| FormatError::Inconsistent(format!("no {key} line"));
        let names = self.fields.ok_or_else(|| missing("FIELDS"))?;
        let sizes = self.size.ok_or_else(|| missing("SIZE"))?;
        let kinds = self.kind.ok_or_else(|| missing("TYPE"))?;
        let counts = self.count.unwrap_or_else(|| vec![1; names.len()]);
        for (key, len) in [
            ("SIZE", sizes.len()),
            ("TYPE", kinds.len()),
            ("COUNT", counts.len()),
        ] {
            if len != names.len() {
                return Err(FormatError::Inconsistent(format!(
                    "{} FIELDS but {len} {key} values",
                    names.len()
                )));
            }
        }
        let width = self.width.ok_or_else(|| missing("WIDTH"))?;
        let height = self.height.unwrap_or(1);
        let points = width
            .checked_mul(height)
            .ok_or_else(|| FormatError::Inconsistent("WIDTH · HEIGHT overflows".into()))?;
        if let Some(declared) = self.points.filter(|&p| p != points) {
            return Err(FormatError::Inconsistent(format!(
                "POINTS {declared} but WIDTH {width} · HEIGHT {height} = {points}"
            )));
        }
        let fields = names
            .into_iter()
            .zip(sizes)
            .zip(kinds)
            .zip(counts)
            .map(|(((name, size), kind), count)| checked_field(name, size, kind, count))
            .collect::<Result<Vec<_>, _>>()?;
        let header = Header {
            fields,
            points,
            encoding,
            data_start,
        };
        header
            .points
            .checked_mul(header.point_size())
            .ok_or_else(|| FormatError::Inconsistent("POINTS · record size overflows".into()))?;
        Ok(header)
    }
}

fn checked_field(
    name: String,
    size: usize,
    kind: Kind,
    count: usize,
) -> Result<Field, FormatError> {
    let bad = |reason: String| FormatError::BadField {
        field: name.clone(),
        reason,
    };
    let size_ok = match kind {
        Kind::Float => matches!(size, 4 | 8),
        Kind::Int | Kind::Uint => matches!(size, 1 | 2 | 4 | 8),
    };
    if !size_ok {
        return Err(bad(format!("SIZE {size} is impossible for TYPE {kind:?}")));
    }
    if count == 0 || count > 1 << 16 {
        return Err(bad(format!("COUNT {count} out of range")));
    }
    Ok(Field {
        name,
        size,
        kind,
        count,
    })
}

fn parse_encoding(values: &[&str]) -> Result<Encoding, String> {
    match values {
        [v] if v.eq_ignore_ascii_case("ascii") => Ok(Encoding::Ascii),
        [v] if v.eq_ignore_ascii_case("binary") => Ok(Encoding::Binary),
        [v] if v.eq_ignore_ascii_case("binary_compressed") => Ok(Encoding::BinaryCompressed),
        _ => Err(format!(
            "DATA {values:?}: expected ascii, binary or binary_compressed"
        )),
    }
}

fn parse_kind(value: &str) -> Result<Kind, String> {
    match value {
        "I" | "i" => Ok(Kind::Int),
        "U" | "u" => Ok(Kind::Uint),
        "F" | "f" => Ok(Kind::Float),
        other => Err(format!("TYPE `{other}`: expected I, U or F")),
    }
}

fn numbers(key: &str, values: &[&str]) -> Result<Vec<usize>, String> {
    values
        .iter()
        .map(|v| v.parse().map_err(|_| format!("{key} `{v}` is not a count")))
        .collect()
}

fn single(key: &str, values: &[&str]) -> Result<usize, String> {
    match numbers(key, values)?.as_slice() {
        [n] => Ok(*n),
        _ => Err(format!("{key} needs one number, got {values:?}")),
    }
}

fn check_viewpoint(values: &[&str]) -> Result<(), String> {
    let numbers: Vec<f64> = values
        .iter()
        .map(|v| {
            v.parse()
                .map_err(|_| format!("VIEWPOINT `{v}` is not a number"))
        })
        .collect::<Result<_, _>>()?;
    if numbers.len() != 7 || numbers.iter().any(|v| !v.is_finite()) {
        return Err(format!("VIEWPOINT needs 7 finite numbers, got {values:?}"));
    }
    Ok(())
}
