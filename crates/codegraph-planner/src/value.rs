//! Conversions between host data and interpreter values, bounded both ways.

use crate::view::GraphView;
use monty_types::MontyObject;
use serde_json::Value;

/// Limits on what `graph.task_memory` may hold, so a planner cannot grow host state unboundedly.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[allow(clippy::struct_field_names)]
pub(crate) struct ValueBudget {
    /// Deepest nesting of lists and dicts.
    pub(crate) max_depth: usize,
    /// Most values in total.
    pub(crate) max_items: usize,
    /// Most bytes of strings in total.
    pub(crate) max_string_bytes: usize,
}

impl Default for ValueBudget {
    fn default() -> Self {
        Self {
            max_depth: 16,
            max_items: 10_000,
            max_string_bytes: 256 * 1024,
        }
    }
}

fn str_obj(s: &str) -> MontyObject {
    MontyObject::String(s.to_owned())
}

/// A JSON value as an interpreter value.
pub(crate) fn json_to_monty(value: &Value) -> MontyObject {
    match value {
        Value::Null => MontyObject::None,
        Value::Bool(b) => MontyObject::Bool(*b),
        Value::Number(n) => match n.as_i64() {
            Some(i) => MontyObject::Int(i),
            None => MontyObject::Float(n.as_f64().unwrap_or(f64::NAN)),
        },
        Value::String(s) => str_obj(s),
        Value::Array(items) => MontyObject::List(items.iter().map(json_to_monty).collect()),
        Value::Object(map) => MontyObject::dict(
            map.iter()
                .map(|(k, v)| (str_obj(k), json_to_monty(v)))
                .collect::<Vec<_>>(),
        ),
    }
}

/// The planner input read by the prelude's `_CgGraph`: tuples, which convert faster than
/// dicts: `(step, instruction, [(id, name, cls, attrs, visible, held_at, held_for)],
/// [(src, rel, dst)], holding,
/// task_memory, seed, [(step, objects, edges, holding)])`.
pub(crate) fn view_to_monty(view: &GraphView) -> MontyObject {
    let history = view
        .history
        .iter()
        .map(|h| {
            MontyObject::Tuple(vec![
                MontyObject::Int(i64::try_from(h.step).unwrap_or(i64::MAX)),
                objects_to_monty(&h.objects),
                edges_to_monty(&h.edges),
                h.holding.as_deref().map_or(MontyObject::None, str_obj),
            ])
        })
        .collect();
    MontyObject::Tuple(vec![
        MontyObject::Int(i64::try_from(view.step).unwrap_or(i64::MAX)),
        str_obj(&view.instruction),
        objects_to_monty(&view.objects),
        edges_to_monty(&view.edges),
        view.holding.as_deref().map_or(MontyObject::None, str_obj),
        MontyObject::List(view.task_memory.iter().map(json_to_monty).collect()),
        MontyObject::Int(i64::try_from(view.seed).unwrap_or(i64::MAX)),
        MontyObject::List(history),
    ])
}

fn objects_to_monty(objects: &[crate::view::ObjView]) -> MontyObject {
    let objects = objects
        .iter()
        .map(|o| {
            let attrs = o
                .attrs
                .iter()
                .map(|(k, v)| (str_obj(k), str_obj(v)))
                .collect::<Vec<_>>();
            MontyObject::Tuple(vec![
                str_obj(&o.id),
                str_obj(&o.name),
                str_obj(&o.cls),
                MontyObject::dict(attrs),
                MontyObject::Bool(o.visible),
                o.held_at.map_or(MontyObject::None, |s| {
                    MontyObject::Int(i64::try_from(s).unwrap_or(i64::MAX))
                }),
                MontyObject::Int(i64::from(o.held_for)),
            ])
        })
        .collect();
    MontyObject::List(objects)
}

fn edges_to_monty(edges: &[crate::view::EdgeView]) -> MontyObject {
    MontyObject::List(
        edges
            .iter()
            .map(|e| MontyObject::Tuple(vec![str_obj(&e.src), str_obj(&e.rel), str_obj(&e.dst)]))
            .collect(),
    )
}

/// The Python type name of a value, for error messages.
pub(crate) fn py_type(value: &MontyObject) -> String {
    match value {
        MontyObject::None => "None".into(),
        MontyObject::Bool(_) => "bool".into(),
        MontyObject::Int(_) | MontyObject::BigInt(_) => "int".into(),
        MontyObject::Float(_) => "float".into(),
        MontyObject::String(_) => "str".into(),
        MontyObject::List(_) => "list".into(),
        MontyObject::Tuple(_) => "tuple".into(),
        MontyObject::Dict(_) => "dict".into(),
        other => other.type_name().to_owned(),
    }
}

/// An interpreter value as JSON, within `budget`; the error says what cannot be stored.
pub(crate) fn monty_to_json(value: MontyObject, budget: ValueBudget) -> Result<Value, String> {
    let mut items = 0usize;
    let mut bytes = 0usize;
    convert(value, 0, budget, &mut items, &mut bytes)
}

fn convert(
    value: MontyObject,
    depth: usize,
    budget: ValueBudget,
    items: &mut usize,
    bytes: &mut usize,
) -> Result<Value, String> {
    *items += 1;
    if *items > budget.max_items {
        return Err(format!("more than {} values", budget.max_items));
    }
    if depth > budget.max_depth {
        return Err(format!("nested deeper than {} levels", budget.max_depth));
    }
    Ok(match value {
        MontyObject::None => Value::Null,
        MontyObject::Bool(b) => Value::Bool(b),
        MontyObject::Int(i) => Value::from(i),
        MontyObject::BigInt(_) => {
            return Err(
                "an int too large for 64 bits (task memory holds ints from -2**63 to 2**63 - 1)"
                    .into(),
            )
        }
        MontyObject::Float(f) => serde_json::Number::from_f64(f)
            .map(Value::Number)
            .ok_or_else(|| format!("the float {f} is not a JSON number"))?,
        MontyObject::String(s) => {
            *bytes += s.len();
            if *bytes > budget.max_string_bytes {
                return Err(format!(
                    "more than {} bytes of text",
                    budget.max_string_bytes
                ));
            }
            Value::String(s)
        }
        MontyObject::List(v) | MontyObject::Tuple(v) => Value::Array(
            v.into_iter()
                .map(|x| convert(x, depth + 1, budget, items, bytes))
                .collect::<Result<_, _>>()?,
        ),
        MontyObject::Dict(pairs) => {
            let mut map = serde_json::Map::new();
            for (k, v) in pairs {
                let MontyObject::String(key) = k else {
                    return Err(format!("dict keys must be str, found {}", py_type(&k)));
                };
                *bytes += key.len();
                map.insert(key, convert(v, depth + 1, budget, items, bytes)?);
            }
            Value::Object(map)
        }
        other => {
            return Err(format!(
                "a value of type {} (only str, int, float, bool, None, list, tuple and dict can be stored)",
                py_type(&other)
            ))
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn json_round_trips_through_the_interpreter_types() {
        let v = json!([1, -2, 2.5, "x", null, true, {"a": [1, {"b": "c"}]}]);
        assert_eq!(
            monty_to_json(json_to_monty(&v), ValueBudget::default()),
            Ok(v)
        );
    }

    #[test]
    fn budgets_are_enforced() {
        let deep = (0..30).fold(json!(1), |acc, _| json!([acc]));
        let err = monty_to_json(json_to_monty(&deep), ValueBudget::default()).unwrap_err();
        assert!(err.contains("nested deeper"), "{err}");
        let many = json!((0..20_000).collect::<Vec<_>>());
        assert!(monty_to_json(json_to_monty(&many), ValueBudget::default())
            .unwrap_err()
            .contains("values"));
        let long = json!("x".repeat(300_000));
        assert!(monty_to_json(json_to_monty(&long), ValueBudget::default())
            .unwrap_err()
            .contains("bytes"));
        let set = MontyObject::Set(vec![MontyObject::Int(1)]);
        assert!(monty_to_json(set, ValueBudget::default())
            .unwrap_err()
            .contains("set"));
        let int_key = MontyObject::dict(vec![(MontyObject::Int(1), MontyObject::None)]);
        assert!(monty_to_json(int_key, ValueBudget::default())
            .unwrap_err()
            .contains("keys must be str"));
        assert!(monty_to_json(MontyObject::Float(f64::NAN), ValueBudget::default()).is_err());
    }
}
