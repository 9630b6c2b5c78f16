//! JSON integers as JSON Schema defines them: any number with a zero fractional part
//! (`68` and `68.0` alike). serde's `usize` refuses `68.0`; clients that compute a
//! count in floating point (JavaScript) send it.

use serde::de::{self, Deserializer, SeqAccess, Visitor};

struct Integral;

impl Visitor<'_> for Integral {
    type Value = usize;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a non-negative integer")
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<usize, E> {
        usize::try_from(v).map_err(|_| E::custom(format!("{v} is too large")))
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<usize, E> {
        usize::try_from(v).map_err(|_| E::custom(format!("{v} is negative")))
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<usize, E> {
        // 2^53: every integer below is exact in f64.
        if v.fract() == 0.0 && (0.0..9_007_199_254_740_992.0).contains(&v) {
            Ok(v as usize)
        } else {
            Err(E::custom(format!("{v} is not a non-negative integer")))
        }
    }
}

/// `#[serde(deserialize_with = "integral::one")]` on a `usize`.
pub fn one<'de, D: Deserializer<'de>>(d: D) -> Result<usize, D::Error> {
    d.deserialize_any(Integral)
}

/// On an `Option<usize>` (with `#[serde(default)]`): `null` is `None` (stored job specs
/// hold it; request bodies are refused with any `null` before they get here).
pub fn optional<'de, D: Deserializer<'de>>(d: D) -> Result<Option<usize>, D::Error> {
    struct Opt;
    impl<'de> Visitor<'de> for Opt {
        type Value = Option<usize>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a non-negative integer or null")
        }
        fn visit_none<E: de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }
        fn visit_unit<E: de::Error>(self) -> Result<Self::Value, E> {
            Ok(None)
        }
        fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
            one(d).map(Some)
        }
    }
    d.deserialize_option(Opt)
}

/// The path of the first `null` in `v` (`requests[0].count`), if any.
pub fn first_null(v: &serde_json::Value) -> Option<String> {
    use serde_json::Value;
    match v {
        Value::Null => Some(String::new()),
        Value::Array(items) => items.iter().enumerate().find_map(|(k, x)| {
            first_null(x).map(|p| {
                format!(
                    "[{k}]{}",
                    if p.starts_with('[') || p.is_empty() {
                        p
                    } else {
                        format!(".{p}")
                    }
                )
            })
        }),
        Value::Object(m) => m.iter().find_map(|(k, x)| {
            first_null(x).map(|p| {
                if p.is_empty() {
                    k.clone()
                } else if p.starts_with('[') {
                    format!("{k}{p}")
                } else {
                    format!("{k}.{p}")
                }
            })
        }),
        _ => None,
    }
}

/// On a `Vec<usize>`.
pub fn list<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<usize>, D::Error> {
    struct List;
    impl<'de> Visitor<'de> for List {
        type Value = Vec<usize>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a list of non-negative integers")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            #[derive(serde::Deserialize)]
            struct One(#[serde(deserialize_with = "one")] usize);
            // No capacity from the size hint: a count is not memory to trust.
            let mut out = Vec::new();
            while let Some(One(v)) = seq.next_element()? {
                out.push(v);
            }
            Ok(out)
        }
    }
    d.deserialize_seq(List)
}

#[cfg(test)]
mod tests {
    #[derive(serde::Deserialize, Debug)]
    struct T {
        #[serde(deserialize_with = "super::one")]
        n: usize,
        #[serde(default, deserialize_with = "super::optional")]
        o: Option<usize>,
        #[serde(default, deserialize_with = "super::list")]
        l: Vec<usize>,
    }

    #[test]
    fn integral_floats_are_integers_and_others_are_refused() {
        let t: T = serde_json::from_str(r#"{"n": 68.0, "o": 3, "l": [0, 1.0, 2]}"#).unwrap();
        assert_eq!((t.n, t.o, t.l), (68, Some(3), vec![0, 1, 2]));
        let t: T = serde_json::from_str(r#"{"n": 1, "o": null}"#).unwrap();
        assert_eq!(t.o, None);
        let v: serde_json::Value =
            serde_json::from_str(r#"{"a": 1, "requests": [{"count": 2}, {"count": null}]}"#)
                .unwrap();
        assert_eq!(super::first_null(&v).as_deref(), Some("requests[1].count"));
        assert_eq!(
            super::first_null(&serde_json::json!({"w": [[1, null]]})).as_deref(),
            Some("w[0][1]")
        );
        assert_eq!(super::first_null(&serde_json::json!({"w": [1]})), None);
        for bad in [
            r#"{"n": 68.5}"#,
            r#"{"n": -1}"#,
            r#"{"n": 1e300}"#,
            r#"{"n": "1"}"#,
        ] {
            assert!(serde_json::from_str::<T>(bad).is_err(), "{bad}");
        }
    }
}
