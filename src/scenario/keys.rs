//! The scenario as a table of dotted keys (`needle.kappa_max`, `cost.r_c`, …): its TOML
//! with every default (`needleplan scenario --print-default`), and reading and setting
//! one numeric key by name (`needleplan study --vary KEY=…`). Errors name `--vary`,
//! the only caller that sets keys by name.

use super::Scenario;
use crate::error::{Error, Result};

impl Scenario {
    /// The scenario as TOML (all values, defaults included).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("scenario serialises")
    }
}

/// Keys that follow another key and may not be varied themselves.
pub const DERIVED: [(&str, &str); 1] = [("cost.a2", "cost.a1")];

/// The type of a numeric key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyKind {
    Integer,
    Float,
    /// An optional key that is unset (e.g. `planner.gamma`): integer or float by its type.
    Unset,
}

/// The scenario as a TOML table.
pub fn as_table(scn: &Scenario) -> toml::Table {
    toml::Table::try_from(scn).expect("scenario serialises")
}

/// Whether `key` is a numeric key of `scn` (set or unset).
pub fn key_kind(scn: &Scenario, key: &str) -> Result<KeyKind> {
    let bad = |msg: String| Error::Param {
        name: "--vary",
        msg,
    };
    let doc = as_table(scn);
    let parts: Vec<&str> = key.split('.').collect();
    let (last, path) = parts.split_last().expect("split gives one part");
    let mut t = &doc;
    for p in path {
        t = match t.get(*p) {
            Some(toml::Value::Table(x)) => x,
            _ => return Err(bad(format!("{key} is not a key of the scenario"))),
        };
    }
    match t.get(*last) {
        Some(toml::Value::Integer(_)) => Ok(KeyKind::Integer),
        Some(toml::Value::Float(_)) => Ok(KeyKind::Float),
        Some(_) => Err(bad(format!("{key} is not a numeric key"))),
        None => {
            // Unset optional keys are valid when the scenario takes them.
            if set_key(scn, key, 1.0, false).is_ok() || set_key(scn, key, 1.0, true).is_ok() {
                Ok(KeyKind::Unset)
            } else {
                Err(bad(format!("{key} is not a key of the scenario")))
            }
        }
    }
}

/// `scn` with the dotted `key` set to `v`; unvalidated (parsing checks types and names).
pub fn set_key(scn: &Scenario, key: &str, v: f64, integer: bool) -> Result<Scenario> {
    let mut doc = as_table(scn);
    let parts: Vec<&str> = key.split('.').collect();
    let (last, path) = parts.split_last().expect("split gives one part");
    let mut t = &mut doc;
    for p in path {
        t = match t.get_mut(*p) {
            Some(toml::Value::Table(x)) => x,
            _ => {
                return Err(Error::Param {
                    name: "--vary",
                    msg: format!("{key} is not a key of the scenario"),
                })
            }
        };
    }
    let value = match t.get(*last) {
        Some(toml::Value::Integer(_)) => toml::Value::Integer(v as i64),
        Some(toml::Value::Float(_)) => toml::Value::Float(v),
        _ if integer => toml::Value::Integer(v as i64),
        _ => toml::Value::Float(v),
    };
    t.insert(last.to_string(), value);
    let mut s: Scenario = toml::Value::Table(doc)
        .try_into()
        .map_err(|e: toml::de::Error| Error::Param {
            name: "--vary",
            msg: format!("{key}: {}", e.message()),
        })?;
    s.base_dir.clone_from(&scn.base_dir);
    Ok(s)
}

impl Scenario {
    /// This scenario with the dotted `key` (any key of `--print-default`, or an optional
    /// key it leaves unset) set to `value`, or reset to its default for `None`; parsed
    /// and validated as a scenario file with that value would be, with the same
    /// messages (an unknown key names the table it is not a field of).
    pub fn with_key(&self, key: &str, value: Option<toml::Value>) -> Result<Scenario> {
        let bad = |msg: String| Error::Scenario(format!("{key}: {msg}"));
        let mut doc = as_table(self);
        let parts: Vec<&str> = key.split('.').collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(bad("not a dotted key (like needle.kappa_max)".into()));
        }
        let (last, path) = parts.split_last().expect("split gives one part");
        let mut t = &mut doc;
        for p in path {
            let next = t
                .entry(p.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            t = match next {
                toml::Value::Table(x) => x,
                _ => return Err(bad(format!("{p} is not a table"))),
            };
        }
        match value {
            Some(v) => {
                t.insert(last.to_string(), v);
            }
            None => {
                t.remove(*last);
            }
        }
        let mut s: Scenario = toml::Value::Table(doc)
            .try_into()
            .map_err(|e: toml::de::Error| bad(e.message().to_string()))?;
        s.base_dir.clone_from(&self.base_dir);
        s.validate()?;
        Ok(s)
    }
}
