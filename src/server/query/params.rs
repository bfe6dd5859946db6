//! The selector parameters of a query (`?x=1;y=2;z=0.5;radius=2`).

use super::error::RequestError;

/// The `name=value` pairs of a selector, in order (Zenoh's own `_`-prefixed ones are skipped).
#[derive(Clone, Debug, Default)]
pub struct Params<'a> {
    pairs: Vec<(&'a str, &'a str)>,
}

impl<'a> Params<'a> {
    /// Splits `a=1;b=2` (a name without `=` has an empty value).
    pub fn parse(text: &'a str) -> Self {
        let pairs = text
            .split(';')
            .filter(|part| !part.is_empty())
            .map(|part| part.split_once('=').unwrap_or((part, "")))
            .filter(|(name, _)| !name.starts_with('_'))
            .collect();
        Self { pairs }
    }

    /// `true` when there is no parameter.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// Rejects any parameter not in `known` (a typo must not be silently ignored).
    pub fn expect_only(&self, known: &[&str]) -> Result<(), RequestError> {
        match self.pairs.iter().find(|(name, _)| !known.contains(name)) {
            Some((name, _)) => Err(RequestError::invalid(format!(
                "unknown parameter `{name}`; this request takes {}",
                known.join(", ")
            ))),
            None => Ok(()),
        }
    }

    /// The raw value of `name`, if given.
    pub fn get(&self, name: &str) -> Option<&'a str> {
        self.pairs.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
    }

    /// A required finite number.
    pub fn f64(&self, name: &str) -> Result<f64, RequestError> {
        self.opt_f64(name)?
            .ok_or_else(|| RequestError::invalid(format!("missing parameter `{name}` (a number)")))
    }

    /// An optional finite number.
    pub fn opt_f64(&self, name: &str) -> Result<Option<f64>, RequestError> {
        let Some(text) = self.get(name) else {
            return Ok(None);
        };
        match text.trim().parse::<f64>() {
            Ok(value) if value.is_finite() => Ok(Some(value)),
            _ => Err(RequestError::invalid(format!(
                "parameter `{name}` = `{text}` is not a finite number"
            ))),
        }
    }

    /// An optional non-negative integer.
    pub fn opt_u32(&self, name: &str) -> Result<Option<u32>, RequestError> {
        let Some(text) = self.get(name) else {
            return Ok(None);
        };
        text.trim().parse::<u32>().map(Some).map_err(|_| {
            RequestError::invalid(format!(
                "parameter `{name}` = `{text}` is not a non-negative integer"
            ))
        })
    }

    /// A required point from three parameters, e.g. `x`, `y`, `z`.
    pub fn point(&self, names: [&str; 3]) -> Result<[f64; 3], RequestError> {
        Ok([
            self.f64(names[0])?,
            self.f64(names[1])?,
            self.f64(names[2])?,
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::server::query::error::ErrorKind;

    #[test]
    fn numbers_are_parsed_and_zenoh_parameters_skipped() {
        let params = Params::parse("x=1;y=-2.5;z=3e1;_time=[now(-1s)..];level=2");
        assert_eq!(params.point(["x", "y", "z"]).unwrap(), [1.0, -2.5, 30.0]);
        assert_eq!(params.opt_u32("level").unwrap(), Some(2));
        assert!(params.expect_only(&["x", "y", "z", "level"]).is_ok());
    }

    #[test]
    fn missing_non_numeric_and_unknown_parameters_name_the_culprit() {
        let params = Params::parse("x=1;y=abc;zz=1;w=NaN");
        let missing = params.f64("z").unwrap_err();
        assert!(
            missing.message.contains("missing parameter `z`"),
            "{missing}"
        );
        let not_number = params.f64("y").unwrap_err();
        assert!(not_number.message.contains("`y` = `abc`"), "{not_number}");
        let nan = params.f64("w").unwrap_err();
        assert_eq!(nan.kind, ErrorKind::InvalidArgument);
        let unknown = params.expect_only(&["x", "y", "z", "w"]).unwrap_err();
        assert!(unknown.message.contains("`zz`"), "{unknown}");
        assert!(Params::parse("level=-1").opt_u32("level").is_err());
    }
}
