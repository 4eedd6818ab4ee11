//! Changing one key of a scenario's TOML before validation: `sil sweep` writes each sampled
//! value into the base scenario's table with [`set_key`], then validates the result like a
//! file ([`crate::Scenario::from_table`]), so a key the format does not know, or a value out
//! of its range, is refused by the same validator with the same key and reason.
//!
//! Keys are the dotted paths of scenario errors: `vehicle.mass_kg`, `fault[0].fraction`,
//! `vehicle.inertia_kg_m2[2]`, `plant.vehicle.thrust_coeff_n_s2`.

use toml::{Table, Value};

/// Why a key could not be set: the path does not fit the table's shape.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{reason}")]
pub struct OverrideError {
    /// What is wrong with the path.
    pub reason: String,
}

#[derive(Debug, Clone, PartialEq, Eq)]
enum Segment {
    Key(String),
    Index(usize),
}

fn parse_path(path: &str) -> Result<Vec<Segment>, OverrideError> {
    let bad = |why: &str| OverrideError {
        reason: format!("`{path}` is not a dotted key path ({why})"),
    };
    let mut out = Vec::new();
    for part in path.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(bad("each part is a bare key such as `fault` or `mass_kg`"));
        }
        out.push(Segment::Key(name.to_owned()));
        while !rest.is_empty() {
            let inner = rest
                .strip_prefix('[')
                .and_then(|r| r.split_once(']'))
                .ok_or_else(|| bad("an index is written `[N]`"))?;
            let i = inner
                .0
                .parse::<usize>()
                .map_err(|_| bad("an index is a non-negative integer"))?;
            out.push(Segment::Index(i));
            rest = inner.1;
        }
    }
    Ok(out)
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a number",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a date",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    }
}

/// Sets the value at dotted `path` in `doc`, creating the tables on the way when they are
/// absent (so `noise.seed` works on a scenario without `[noise]`), and appending an element
/// when the index is one past the end of an array (so `fault[1].motor` adds a second fault to
/// a scenario with one). It does not check that the key means anything: validate the result
/// with [`crate::Scenario::from_table`], which refuses unknown keys and bad values.
pub fn set_key(doc: &mut Table, path: &str, value: Value) -> Result<(), OverrideError> {
    let segments = parse_path(path)?;
    let mut here = String::new();
    let mut slot: SlotMut<'_> = SlotMut::Table(doc);
    for (n, seg) in segments.iter().enumerate() {
        let last = n + 1 == segments.len();
        let next_is_index = matches!(segments.get(n + 1), Some(Segment::Index(_)));
        let fresh = || {
            if next_is_index {
                Value::Array(Vec::new())
            } else {
                Value::Table(Table::new())
            }
        };
        let target: &mut Value = match (slot, seg) {
            (SlotMut::Table(t), Segment::Key(k)) => {
                here = if here.is_empty() {
                    k.clone()
                } else {
                    format!("{here}.{k}")
                };
                if last {
                    t.insert(k.clone(), value);
                    return Ok(());
                }
                t.entry(k.clone()).or_insert_with(fresh)
            }
            (SlotMut::Array(a), Segment::Index(i)) => {
                here = format!("{here}[{i}]");
                let len = a.len();
                if *i > len {
                    return Err(OverrideError {
                        reason: format!(
                            "`{here}`: index past the end (the array has {len} elements; add them in order from [{len}])"
                        ),
                    });
                }
                if last {
                    if *i == len {
                        a.push(value);
                    } else {
                        a[*i] = value;
                    }
                    return Ok(());
                }
                if *i == len {
                    a.push(fresh());
                }
                &mut a[*i]
            }
            (SlotMut::Table(_), Segment::Index(_)) => {
                return Err(OverrideError {
                    reason: format!("`{here}` is a table, not an array"),
                });
            }
            (SlotMut::Array(_), Segment::Key(k)) => {
                return Err(OverrideError {
                    reason: format!("`{here}` is an array: index it (`{here}[0].{k}`)"),
                });
            }
        };
        slot = match target {
            Value::Table(t) => SlotMut::Table(t),
            Value::Array(a) => SlotMut::Array(a),
            other => {
                return Err(OverrideError {
                    reason: format!("`{here}` is {}, so it has no keys", kind(other)),
                });
            }
        };
    }
    // `parse_path` never returns an empty path, and the loop returns at the last segment.
    Err(OverrideError {
        reason: format!("`{path}` is empty"),
    })
}

enum SlotMut<'a> {
    Table(&'a mut Table),
    Array(&'a mut Vec<Value>),
}

/// The value at dotted `path` in `doc`, if there is one.
pub fn get_key<'a>(doc: &'a Table, path: &str) -> Option<&'a Value> {
    let segments = parse_path(path).ok()?;
    let mut iter = segments.iter();
    let Some(Segment::Key(first)) = iter.next() else {
        return None;
    };
    let mut v = doc.get(first)?;
    for seg in iter {
        v = match (v, seg) {
            (Value::Table(t), Segment::Key(k)) => t.get(k)?,
            (Value::Array(a), Segment::Index(i)) => a.get(*i)?,
            _ => return None,
        };
    }
    Some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc() -> Table {
        "name = \"x\"\n[vehicle]\nmass_kg = 2.0\ninertia_kg_m2 = [1.0, 1.0, 1.0]\n[[fault]]\nmotor = 1\n"
            .parse()
            .unwrap()
    }

    #[test]
    fn sets_existing_nested_indexed_and_new_keys() {
        let mut d = doc();
        set_key(&mut d, "vehicle.mass_kg", Value::Float(2.5)).unwrap();
        set_key(&mut d, "vehicle.inertia_kg_m2[2]", Value::Float(3.0)).unwrap();
        set_key(&mut d, "fault[0].motor", Value::Integer(3)).unwrap();
        set_key(&mut d, "fault[1].motor", Value::Integer(4)).unwrap();
        set_key(&mut d, "noise.seed", Value::Integer(7)).unwrap();
        assert_eq!(get_key(&d, "vehicle.mass_kg"), Some(&Value::Float(2.5)));
        assert_eq!(
            get_key(&d, "vehicle.inertia_kg_m2[2]"),
            Some(&Value::Float(3.0))
        );
        assert_eq!(get_key(&d, "fault[0].motor"), Some(&Value::Integer(3)));
        assert_eq!(get_key(&d, "fault[1].motor"), Some(&Value::Integer(4)));
        assert_eq!(get_key(&d, "noise.seed"), Some(&Value::Integer(7)));
    }

    #[test]
    fn refuses_paths_that_do_not_fit_the_shape() {
        let mut d = doc();
        let e = set_key(&mut d, "fault[3].motor", Value::Integer(1)).unwrap_err();
        assert!(e.reason.contains("index past the end"), "{e}");
        let e = set_key(&mut d, "vehicle.mass_kg.x", Value::Integer(1)).unwrap_err();
        assert!(e.reason.contains("is a number, so it has no keys"), "{e}");
        let e = set_key(&mut d, "fault.motor", Value::Integer(1)).unwrap_err();
        assert!(e.reason.contains("is an array"), "{e}");
        let e = set_key(&mut d, "vehicle..mass", Value::Integer(1)).unwrap_err();
        assert!(e.reason.contains("not a dotted key path"), "{e}");
    }
}
