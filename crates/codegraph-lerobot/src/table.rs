//! Frame tables: lerobot's data parquet files read into typed columns and written back with
//! the `huggingface` schema metadata the `datasets` library reads features from.

use crate::error::{io_err, LeRobotError, Result};
use crate::info::{CodebaseVersion, Feature, Features};
use arrow_array::builder::{BinaryBuilder, StringBuilder};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int64Type};
use arrow_array::{
    Array, ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, Float64Array, Int64Array,
    RecordBatch, StringArray, StructArray,
};
use arrow_schema::{DataType, Field, Fields, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

/// An image cell: encoded bytes (PNG) and the original path lerobot keeps beside them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ImageCell {
    /// The encoded image.
    pub bytes: Vec<u8>,
    /// `path` of the `datasets` Image struct (`None` when not recorded).
    pub path: Option<String>,
}

/// One column of a frame table.
#[derive(Clone, Debug, PartialEq)]
pub enum Column {
    /// `float32` scalars.
    F32(Vec<f32>),
    /// `float64` scalars.
    F64(Vec<f64>),
    /// `int64` scalars.
    I64(Vec<i64>),
    /// `bool` scalars.
    Bool(Vec<bool>),
    /// Strings.
    Str(Vec<String>),
    /// Fixed-length `float32` vectors, row-major.
    F32List {
        /// Values per row.
        len: usize,
        /// `rows * len` values.
        values: Vec<f32>,
    },
    /// Images (`datasets`' Image: a struct of bytes and path).
    Image(Vec<ImageCell>),
}

impl Column {
    /// Rows in the column.
    pub fn rows(&self) -> usize {
        match self {
            Self::F32(v) => v.len(),
            Self::F64(v) => v.len(),
            Self::I64(v) => v.len(),
            Self::Bool(v) => v.len(),
            Self::Str(v) => v.len(),
            Self::F32List { len, values } => values.len() / (*len).max(1),
            Self::Image(v) => v.len(),
        }
    }

    /// Numeric values as f64, row-major, with the values per row (for stats); `None` for
    /// strings and images.
    pub fn numeric(&self) -> Option<(Vec<f64>, usize)> {
        Some(match self {
            Self::F32(v) => (v.iter().map(|&x| x as f64).collect(), 1),
            Self::F64(v) => (v.clone(), 1),
            Self::I64(v) => (v.iter().map(|&x| x as f64).collect(), 1),
            Self::Bool(v) => (v.iter().map(|&x| f64::from(u8::from(x))).collect(), 1),
            Self::F32List { len, values } => (values.iter().map(|&x| x as f64).collect(), *len),
            Self::Str(_) | Self::Image(_) => return None,
        })
    }

    /// Rows `start..end` of the column.
    #[must_use]
    pub fn slice(&self, start: usize, end: usize) -> Self {
        match self {
            Self::F32(v) => Self::F32(v[start..end].to_vec()),
            Self::F64(v) => Self::F64(v[start..end].to_vec()),
            Self::I64(v) => Self::I64(v[start..end].to_vec()),
            Self::Bool(v) => Self::Bool(v[start..end].to_vec()),
            Self::Str(v) => Self::Str(v[start..end].to_vec()),
            Self::F32List { len, values } => Self::F32List {
                len: *len,
                values: values[start * len..end * len].to_vec(),
            },
            Self::Image(v) => Self::Image(v[start..end].to_vec()),
        }
    }
}

/// The frames of one episode (or file): named columns of equal length, in column order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameTable {
    /// Columns in file order.
    pub columns: Vec<(String, Column)>,
}

impl FrameTable {
    /// Rows.
    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |(_, c)| c.rows())
    }

    /// The column called `key`.
    pub fn get(&self, key: &str) -> Option<&Column> {
        self.columns.iter().find(|(k, _)| k == key).map(|(_, c)| c)
    }

    /// The column, or an error listing the others.
    pub fn require(&self, key: &str) -> Result<&Column> {
        self.get(key).ok_or_else(|| LeRobotError::MissingKey {
            key: key.to_owned(),
            available: self
                .columns
                .iter()
                .map(|(k, _)| k.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        })
    }

    /// Replaces or appends a column.
    pub fn set(&mut self, key: &str, column: Column) {
        match self.columns.iter_mut().find(|(k, _)| k == key) {
            Some((_, c)) => *c = column,
            None => self.columns.push((key.to_owned(), column)),
        }
    }

    /// An `int64` column's values.
    pub fn i64s(&self, key: &str) -> Result<&[i64]> {
        match self.require(key)? {
            Column::I64(v) => Ok(v),
            _ => Err(LeRobotError::Invalid(format!(
                "column {key:?} is not int64"
            ))),
        }
    }

    /// Rows `start..end`.
    #[must_use]
    pub fn slice(&self, start: usize, end: usize) -> Self {
        Self {
            columns: self
                .columns
                .iter()
                .map(|(k, c)| (k.clone(), c.slice(start, end)))
                .collect(),
        }
    }

    /// Reads a data parquet file.
    pub fn read(path: &Path) -> Result<Self> {
        let perr = |message: String| LeRobotError::Parquet {
            path: path.to_owned(),
            message,
        };
        let file = std::fs::File::open(path).map_err(io_err(path))?;
        let reader = ParquetRecordBatchReaderBuilder::try_new(file)
            .map_err(|e| perr(e.to_string()))?
            .build()
            .map_err(|e| perr(e.to_string()))?;
        let mut table: Option<FrameTable> = None;
        for batch in reader {
            let batch = batch.map_err(|e| perr(e.to_string()))?;
            let part = Self::from_batch(&batch).map_err(perr)?;
            match &mut table {
                None => table = Some(part),
                Some(t) => t.append(part).map_err(perr)?,
            }
        }
        Ok(table.unwrap_or_default())
    }

    fn append(&mut self, other: FrameTable) -> std::result::Result<(), String> {
        for ((k, a), (_, b)) in self.columns.iter_mut().zip(other.columns) {
            match (a, b) {
                (Column::F32(a), Column::F32(b)) => a.extend(b),
                (Column::F64(a), Column::F64(b)) => a.extend(b),
                (Column::I64(a), Column::I64(b)) => a.extend(b),
                (Column::Bool(a), Column::Bool(b)) => a.extend(b),
                (Column::Str(a), Column::Str(b)) => a.extend(b),
                (Column::F32List { values: a, .. }, Column::F32List { values: b, .. }) => {
                    a.extend(b);
                }
                (Column::Image(a), Column::Image(b)) => a.extend(b),
                _ => return Err(format!("column {k:?} changes type between row groups")),
            }
        }
        Ok(())
    }

    fn from_batch(batch: &RecordBatch) -> std::result::Result<Self, String> {
        let schema = batch.schema();
        let mut columns = Vec::new();
        for (field, array) in schema.fields().iter().zip(batch.columns()) {
            let name = field.name();
            let col = column_of(array).map_err(|why| format!("column {name:?}: {why}"))?;
            columns.push((name.clone(), col));
        }
        Ok(Self { columns })
    }

    /// Writes the table as lerobot does (snappy, `huggingface` features metadata), to a
    /// temporary name renamed into place.
    pub fn write(&self, path: &Path, version: CodebaseVersion, features: &Features) -> Result<()> {
        let perr = |message: String| LeRobotError::Parquet {
            path: path.to_owned(),
            message,
        };
        let mut fields = Vec::new();
        let mut arrays: Vec<ArrayRef> = Vec::new();
        for (name, col) in &self.columns {
            let (field, array) = array_of(name, col).map_err(perr)?;
            fields.push(field);
            arrays.push(array);
        }
        let metadata = HashMap::from([(
            "huggingface".to_owned(),
            huggingface_metadata(version, features, &self.columns),
        )]);
        let schema = Arc::new(Schema::new_with_metadata(fields, metadata));
        let batch =
            RecordBatch::try_new(schema.clone(), arrays).map_err(|e| perr(e.to_string()))?;
        crate::fsx::write_atomic(path, |file| {
            let props = WriterProperties::builder()
                .set_compression(Compression::SNAPPY)
                .build();
            let mut w =
                ArrowWriter::try_new(file, schema, Some(props)).map_err(|e| perr(e.to_string()))?;
            w.write(&batch).map_err(|e| perr(e.to_string()))?;
            w.close().map_err(|e| perr(e.to_string()))?;
            Ok(())
        })
    }
}

fn column_of(array: &ArrayRef) -> std::result::Result<Column, String> {
    // A null would otherwise read as 0 (or an empty image): refuse it.
    if array.null_count() > 0 {
        return Err(format!("{} with null values", array.data_type()));
    }
    Ok(match array.data_type() {
        DataType::Float32 => Column::F32(array.as_primitive::<Float32Type>().values().to_vec()),
        DataType::Float64 => Column::F64(array.as_primitive::<Float64Type>().values().to_vec()),
        DataType::Int64 => Column::I64(array.as_primitive::<Int64Type>().values().to_vec()),
        DataType::Boolean => Column::Bool(
            array
                .as_boolean()
                .iter()
                .map(|b| b.unwrap_or(false))
                .collect(),
        ),
        DataType::Utf8 => Column::Str(
            array
                .as_string::<i32>()
                .iter()
                .map(|s| s.unwrap_or("").to_owned())
                .collect(),
        ),
        DataType::LargeUtf8 => Column::Str(
            array
                .as_string::<i64>()
                .iter()
                .map(|s| s.unwrap_or("").to_owned())
                .collect(),
        ),
        DataType::FixedSizeList(inner, len) if inner.data_type() == &DataType::Float32 => {
            let list = array.as_fixed_size_list();
            if list.values().null_count() > 0 {
                return Err("a vector with null entries".into());
            }
            let values = list.values().as_primitive::<Float32Type>();
            let (off, n) = (list.offset() * *len as usize, list.len() * *len as usize);
            Column::F32List {
                len: *len as usize,
                values: values.values()[off..off + n].to_vec(),
            }
        }
        DataType::List(inner) if inner.data_type() == &DataType::Float32 => {
            let list = array.as_list::<i32>();
            let mut values = Vec::new();
            let mut len = None;
            for row in list.iter() {
                let row = row.ok_or("a null vector")?;
                let row = row.as_primitive::<Float32Type>();
                if *len.get_or_insert(row.len()) != row.len() {
                    return Err("vectors of different lengths".into());
                }
                values.extend_from_slice(row.values());
            }
            Column::F32List {
                len: len.unwrap_or(0),
                values,
            }
        }
        DataType::Struct(fields) if fields.find("bytes").is_some() => {
            let s = array.as_struct();
            let bytes = s.column_by_name("bytes").ok_or("no bytes")?;
            let paths = s.column_by_name("path");
            let mut cells = Vec::with_capacity(s.len());
            for i in 0..s.len() {
                let b = match bytes.data_type() {
                    DataType::Binary => bytes.as_binary::<i32>().value(i).to_vec(),
                    DataType::LargeBinary => bytes.as_binary::<i64>().value(i).to_vec(),
                    t => return Err(format!("image bytes of type {t}")),
                };
                let path = paths.and_then(|p| {
                    let p = p.as_string_opt::<i32>()?;
                    (!p.is_null(i)).then(|| p.value(i).to_owned())
                });
                cells.push(ImageCell { bytes: b, path });
            }
            Column::Image(cells)
        }
        other => return Err(format!("unsupported type {other}")),
    })
}

fn array_of(name: &str, col: &Column) -> std::result::Result<(Field, ArrayRef), String> {
    Ok(match col {
        Column::F32(v) => (
            Field::new(name, DataType::Float32, true),
            Arc::new(Float32Array::from(v.clone())),
        ),
        Column::F64(v) => (
            Field::new(name, DataType::Float64, true),
            Arc::new(Float64Array::from(v.clone())),
        ),
        Column::I64(v) => (
            Field::new(name, DataType::Int64, true),
            Arc::new(Int64Array::from(v.clone())),
        ),
        Column::Bool(v) => (
            Field::new(name, DataType::Boolean, true),
            Arc::new(BooleanArray::from(v.clone())),
        ),
        Column::Str(v) => (
            Field::new(name, DataType::Utf8, true),
            Arc::new(StringArray::from(v.clone())),
        ),
        Column::F32List { len, values } => {
            let item = Arc::new(Field::new("element", DataType::Float32, true));
            let list = FixedSizeListArray::try_new(
                item.clone(),
                *len as i32,
                Arc::new(Float32Array::from(values.clone())),
                None,
            )
            .map_err(|e| e.to_string())?;
            (
                Field::new(name, DataType::FixedSizeList(item, *len as i32), true),
                Arc::new(list),
            )
        }
        Column::Image(cells) => {
            let mut bytes = BinaryBuilder::new();
            let mut paths = StringBuilder::new();
            for c in cells {
                bytes.append_value(&c.bytes);
                match &c.path {
                    Some(p) => paths.append_value(p),
                    None => paths.append_null(),
                }
            }
            let fields = Fields::from(vec![
                Field::new("bytes", DataType::Binary, true),
                Field::new("path", DataType::Utf8, true),
            ]);
            let s = StructArray::try_new(
                fields.clone(),
                vec![Arc::new(bytes.finish()), Arc::new(paths.finish())],
                None,
            )
            .map_err(|e| e.to_string())?;
            (
                Field::new(name, DataType::Struct(fields), true),
                Arc::new(s),
            )
        }
    })
}

/// `{"info": {"features": {...}}}`: the `datasets` feature types of the columns, as lerobot's
/// `get_hf_features_from_features` gives them (`Sequence` in v2.1, `List` in v3.0).
fn huggingface_metadata(
    version: CodebaseVersion,
    features: &Features,
    columns: &[(String, Column)],
) -> String {
    let seq = match version {
        CodebaseVersion::V2_1 => "Sequence",
        CodebaseVersion::V3_0 => "List",
    };
    let mut parts = Vec::new();
    for (name, col) in columns {
        let feature: Option<&Feature> = features.get(name);
        let dtype = feature.map_or("", |f| f.dtype.as_str());
        let value = match col {
            Column::Image(_) => serde_json::json!({"_type": "Image"}),
            Column::F32List { len, .. } => serde_json::json!({
                "feature": {"dtype": "float32", "_type": "Value"}, "length": len, "_type": seq
            }),
            Column::F32(_) => serde_json::json!({"dtype": "float32", "_type": "Value"}),
            Column::F64(_) => serde_json::json!({"dtype": "float64", "_type": "Value"}),
            Column::I64(_) => serde_json::json!({"dtype": "int64", "_type": "Value"}),
            Column::Bool(_) => serde_json::json!({"dtype": "bool", "_type": "Value"}),
            Column::Str(_) => {
                serde_json::json!({"dtype": if dtype.is_empty() { "string" } else { dtype }, "_type": "Value"})
            }
        };
        parts.push(format!(
            "{}: {}",
            serde_json::to_string(name).unwrap_or_default(),
            ordered_hf(&value)
        ));
    }
    format!("{{\"info\": {{\"features\": {{{}}}}}}}", parts.join(", "))
}

/// The `datasets` type objects with their keys in `datasets`' order (`feature`, `length`,
/// `dtype` before `_type`).
fn ordered_hf(v: &serde_json::Value) -> String {
    let Some(map) = v.as_object() else {
        return v.to_string();
    };
    let order = ["feature", "dtype", "length", "_type"];
    let fields: Vec<String> = order
        .iter()
        .filter_map(|k| map.get(*k).map(|x| format!("\"{k}\": {}", ordered_hf(x))))
        .collect();
    format!("{{{}}}", fields.join(", "))
}
