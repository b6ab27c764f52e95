//! Serde for settings where infinity means "no bound". JSON has no number for infinity (serde_json
//! writes null and cannot read it back), so such a value is written as the string `"inf"` (or `"-inf"`);
//! a finite value stays a number. Numbers, including TOML's `inf`, and those strings are read.

use serde::de::{self, Visitor};
use serde::{Deserializer, Serializer};

pub(crate) fn serialize<S: Serializer>(value: &f64, serializer: S) -> Result<S::Ok, S::Error> {
    match *value {
        v if v == f64::INFINITY => serializer.serialize_str("inf"),
        v if v == f64::NEG_INFINITY => serializer.serialize_str("-inf"),
        v => serializer.serialize_f64(v),
    }
}

pub(crate) fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    deserializer.deserialize_any(NumberOrInf)
}

struct NumberOrInf;

impl<'de> Visitor<'de> for NumberOrInf {
    type Value = f64;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a number or \"inf\"")
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
        Ok(v)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
        Ok(v as f64)
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
        Ok(v as f64)
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<f64, E> {
        match v {
            "inf" | "+inf" | "infinity" => Ok(f64::INFINITY),
            "-inf" | "-infinity" => Ok(f64::NEG_INFINITY),
            _ => Err(E::invalid_value(de::Unexpected::Str(v), &self)),
        }
    }
}

#[cfg(test)]
mod tests {
    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct Bound {
        #[serde(with = "super")]
        limit_m: f64,
    }

    #[test]
    fn infinity_round_trips_through_json_and_toml_and_finite_values_stay_numbers() {
        for v in [f64::INFINITY, f64::NEG_INFINITY, 1.5, 0.0] {
            let json = serde_json::to_string(&Bound { limit_m: v }).unwrap();
            assert_eq!(
                serde_json::from_str::<Bound>(&json).unwrap().limit_m,
                v,
                "{json}"
            );
            let toml_text = toml::to_string(&Bound { limit_m: v }).unwrap();
            assert_eq!(
                toml::from_str::<Bound>(&toml_text).unwrap().limit_m,
                v,
                "{toml_text}"
            );
        }
        assert_eq!(
            serde_json::to_string(&Bound { limit_m: 1.5 }).unwrap(),
            r#"{"limit_m":1.5}"#
        );
        assert_eq!(
            serde_json::to_string(&Bound {
                limit_m: f64::INFINITY
            })
            .unwrap(),
            r#"{"limit_m":"inf"}"#
        );
        assert_eq!(
            toml::from_str::<Bound>("limit_m = inf").unwrap().limit_m,
            f64::INFINITY
        );
        let err = serde_json::from_str::<Bound>(r#"{"limit_m":"far"}"#)
            .unwrap_err()
            .to_string();
        assert!(err.contains("\"far\""), "{err}");
        assert!(serde_json::from_str::<Bound>(r#"{"limit_m":null}"#).is_err());
        assert_eq!(toml::from_str::<Bound>("limit_m = 2").unwrap().limit_m, 2.0);
        let err = toml::from_str::<Bound>("limit_m = true").unwrap_err().to_string();
        assert!(err.contains("a number or \"inf\""), "{err}");
    }
}
