//! JSON as lerobot's Python writes it: `json.dump(..., indent=4)` with keys in a given order,
//! and JSON lines (`jsonlines`, compact with `", "` and `": "` separators).

use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};
use serde_json::Value;

struct Ordered<'a>(&'a [(&'a str, Value)]);

impl Serialize for Ordered<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in self.0 {
            map.serialize_entry(k, v)?;
        }
        map.end()
    }
}

/// An object with `fields` in this order, indented by 4 like Python's `json.dump(indent=4)`.
pub(crate) fn pretty_ordered(fields: &[(&str, Value)]) -> String {
    let mut out = Vec::new();
    let fmt = serde_json::ser::PrettyFormatter::with_indent(b"    ");
    let mut ser = serde_json::Serializer::with_formatter(&mut out, fmt);
    // Serializing a Value into memory cannot fail.
    let _ = Ordered(fields).serialize(&mut ser);
    String::from_utf8(out).unwrap_or_default()
}

/// Python's `json.dumps` separators (`", "` and `": "`), no indent: lerobot's JSON lines.
struct PythonCompact;

impl serde_json::ser::Formatter for PythonCompact {
    fn begin_array_value<W: ?Sized + std::io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> std::io::Result<()> {
        if first {
            Ok(())
        } else {
            w.write_all(b", ")
        }
    }
    fn begin_object_key<W: ?Sized + std::io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> std::io::Result<()> {
        if first {
            Ok(())
        } else {
            w.write_all(b", ")
        }
    }
    fn begin_object_value<W: ?Sized + std::io::Write>(&mut self, w: &mut W) -> std::io::Result<()> {
        w.write_all(b": ")
    }
}

/// One JSON line as lerobot's `jsonlines` writes it.
pub(crate) fn python_line<T: Serialize + ?Sized>(value: &T) -> String {
    let mut out = Vec::new();
    let mut ser = serde_json::Serializer::with_formatter(&mut out, PythonCompact);
    let _ = value.serialize(&mut ser);
    String::from_utf8(out).unwrap_or_default()
}

/// An ordered object for [`python_line`] and [`pretty_ordered`].
pub(crate) struct OrderedFields<'a>(pub(crate) &'a [(&'a str, Value)]);

impl Serialize for OrderedFields<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        Ordered(self.0).serialize(s)
    }
}
