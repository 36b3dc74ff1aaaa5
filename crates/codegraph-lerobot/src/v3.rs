//! Codebase v3.0 metadata: `meta/tasks.parquet` (pandas-indexed by task), the episodes table
//! `meta/episodes/chunk-*/file-*.parquet` and `meta/stats.json`.

use crate::error::{io_err, LeRobotError, Result};
use crate::info::DatasetInfo;
use crate::meta::{fill_template, EpisodeMeta, VideoSpan};
use crate::stats::{DatasetStats, FeatureStats, QUANTILES};
use arrow_array::builder::{Float64Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int64Type};
use arrow_array::{Array, ArrayRef, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn perr(path: &Path) -> impl Fn(String) -> LeRobotError + '_ {
    move |message| LeRobotError::Parquet {
        path: path.to_owned(),
        message,
    }
}

fn read_batches(path: &Path) -> Result<Vec<RecordBatch>> {
    let file = std::fs::File::open(path).map_err(io_err(path))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| perr(path)(e.to_string()))?
        .build()
        .map_err(|e| perr(path)(e.to_string()))?;
    reader
        .map(|b| b.map_err(|e| perr(path)(e.to_string())))
        .collect()
}

fn files_under(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    if !dir.is_dir() {
        return Ok(out);
    }
    for entry in std::fs::read_dir(dir).map_err(io_err(dir))? {
        let path = entry.map_err(io_err(dir))?.path();
        if path.is_dir() {
            out.extend(files_under(&path)?);
        } else if path.extension().is_some_and(|e| e == "parquet")
            && !path
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}

fn i64_at(batch: &RecordBatch, name: &str, row: usize, path: &Path) -> Result<i64> {
    let col = batch
        .column_by_name(name)
        .ok_or_else(|| perr(path)(format!("no column {name:?}")))?;
    match col.data_type() {
        DataType::Int64 => Ok(col.as_primitive::<Int64Type>().value(row)),
        t => Err(perr(path)(format!("column {name:?} is {t}, not int64"))),
    }
}

fn f64_at(batch: &RecordBatch, name: &str, row: usize, path: &Path) -> Result<f64> {
    let col = batch
        .column_by_name(name)
        .ok_or_else(|| perr(path)(format!("no column {name:?}")))?;
    match col.data_type() {
        DataType::Float64 => Ok(col.as_primitive::<Float64Type>().value(row)),
        t => Err(perr(path)(format!("column {name:?} is {t}, not float64"))),
    }
}

/// Every number in a (nested) list cell, flattened.
fn flat_f64(array: &dyn Array, row: usize) -> Vec<f64> {
    match array.data_type() {
        DataType::List(_) => {
            let Some(list) = array.as_list_opt::<i32>() else {
                return Vec::new();
            };
            let inner = list.value(row);
            (0..inner.len())
                .flat_map(|i| flat_f64(inner.as_ref(), i))
                .collect()
        }
        DataType::Float64 => vec![array.as_primitive::<Float64Type>().value(row)],
        DataType::Int64 => vec![array.as_primitive::<Int64Type>().value(row) as f64],
        _ => Vec::new(),
    }
}

/// Reads the task table and the episodes table.
pub(crate) fn read_meta(
    root: &Path,
    info: &DatasetInfo,
) -> Result<(Vec<String>, Vec<EpisodeMeta>)> {
    let tasks_path = root.join("meta/tasks.parquet");
    let mut tasks: Vec<(i64, String)> = Vec::new();
    for batch in read_batches(&tasks_path)? {
        let names = batch
            .column_by_name("task")
            .and_then(|c| c.as_string_opt::<i32>().cloned())
            .ok_or_else(|| perr(&tasks_path)("no string column \"task\"".into()))?;
        for row in 0..batch.num_rows() {
            tasks.push((
                i64_at(&batch, "task_index", row, &tasks_path)?,
                names.value(row).to_owned(),
            ));
        }
    }
    tasks.sort();
    let tasks = tasks.into_iter().map(|(_, t)| t).collect();

    let video_keys = info.features.video_keys();
    let mut episodes = Vec::new();
    for path in files_under(&root.join("meta/episodes"))? {
        for batch in read_batches(&path)? {
            let task_lists = batch
                .column_by_name("tasks")
                .and_then(|c| c.as_list_opt::<i32>().cloned());
            for row in 0..batch.num_rows() {
                let index = i64_at(&batch, "episode_index", row, &path)? as u64;
                let length = i64_at(&batch, "length", row, &path)? as usize;
                let nums = [
                    (
                        "chunk_index",
                        i64_at(&batch, "data/chunk_index", row, &path)? as u64,
                    ),
                    (
                        "file_index",
                        i64_at(&batch, "data/file_index", row, &path)? as u64,
                    ),
                ];
                let data_path = root.join(fill_template(&info.data_path, &[], &nums));
                let mut videos = BTreeMap::new();
                for key in &video_keys {
                    let p = |s: &str| format!("videos/{key}/{s}");
                    let nums = [
                        (
                            "chunk_index",
                            i64_at(&batch, &p("chunk_index"), row, &path)? as u64,
                        ),
                        (
                            "file_index",
                            i64_at(&batch, &p("file_index"), row, &path)? as u64,
                        ),
                    ];
                    let template = info
                        .video_path
                        .as_deref()
                        .unwrap_or(crate::CodebaseVersion::V3_0.video_path());
                    videos.insert(
                        key.clone(),
                        VideoSpan {
                            path: root.join(fill_template(template, &[("video_key", key)], &nums)),
                            from_s: f64_at(&batch, &p("from_timestamp"), row, &path)?,
                            to_s: f64_at(&batch, &p("to_timestamp"), row, &path)?,
                        },
                    );
                }
                let ep_tasks = task_lists
                    .as_ref()
                    .map(|l| {
                        let v = l.value(row);
                        v.as_string_opt::<i32>()
                            .map(|s| s.iter().flatten().map(str::to_owned).collect())
                            .unwrap_or_default()
                    })
                    .unwrap_or_default();
                let stats = episode_stats(&batch, row, info);
                episodes.push(EpisodeMeta {
                    index,
                    tasks: ep_tasks,
                    length,
                    data_path,
                    videos,
                    stats,
                });
            }
        }
    }
    episodes.sort_by_key(|e| e.index);
    Ok((tasks, episodes))
}

fn episode_stats(batch: &RecordBatch, row: usize, info: &DatasetInfo) -> Option<DatasetStats> {
    let mut out = Vec::new();
    for (key, feature) in &info.features.0 {
        let get = |s: &str| {
            batch
                .column_by_name(&format!("stats/{key}/{s}"))
                .map(|c| flat_f64(c.as_ref(), row))
        };
        let (Some(min), Some(max), Some(mean), Some(std), Some(count)) = (
            get("min"),
            get("max"),
            get("mean"),
            get("std"),
            get("count"),
        ) else {
            continue;
        };
        let quantiles = QUANTILES.iter().map(|(_, q)| get(q)).collect();
        out.push((
            key.clone(),
            FeatureStats {
                min,
                max,
                mean,
                std,
                count: count.first().copied().unwrap_or(0.0) as u64,
                quantiles,
                image: feature.is_visual(),
            },
        ));
    }
    (!out.is_empty()).then_some(DatasetStats(out))
}

/// One episode's row of the v3.0 episodes table.
#[derive(Clone, Debug)]
pub(crate) struct EpisodeRow {
    pub(crate) index: u64,
    pub(crate) tasks: Vec<String>,
    pub(crate) length: u64,
    pub(crate) data_chunk_file: (u64, u64),
    pub(crate) from_index: u64,
    /// Per video key: chunk, file, from, to.
    pub(crate) videos: Vec<(String, (u64, u64), f64, f64)>,
    pub(crate) stats: DatasetStats,
}

/// Writes `meta/tasks.parquet` as pandas writes a task-indexed frame.
pub(crate) fn write_tasks(root: &Path, tasks: &[String]) -> Result<()> {
    let path = root.join("meta/tasks.parquet");
    let pandas = format!(
        concat!(
            r#"{{"index_columns": ["task"], "column_indexes": [{{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {{"encoding": "UTF-8"}}}}], "#,
            r#""columns": [{{"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null}}, "#,
            r#"{{"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}}], "#,
            r#""attributes": {{}}, "creator": {{"library": "codegraph", "version": "{}"}}, "pandas_version": "2.3.3"}}"#
        ),
        env!("CARGO_PKG_VERSION")
    );
    let schema = Arc::new(Schema::new_with_metadata(
        vec![
            Field::new("task_index", DataType::Int64, true),
            Field::new("task", DataType::Utf8, true),
        ],
        HashMap::from([("pandas".to_owned(), pandas)]),
    ));
    let arrays: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from(
            (0..tasks.len() as i64).collect::<Vec<_>>(),
        )),
        Arc::new(StringArray::from(tasks.to_vec())),
    ];
    write_batch(&path, schema, arrays)
}

fn write_batch(path: &Path, schema: Arc<Schema>, arrays: Vec<ArrayRef>) -> Result<()> {
    let batch =
        RecordBatch::try_new(schema.clone(), arrays).map_err(|e| perr(path)(e.to_string()))?;
    crate::fsx::write_atomic(path, |file| {
        let props = WriterProperties::builder()
            .set_compression(Compression::SNAPPY)
            .build();
        let mut w = ArrowWriter::try_new(file, schema, Some(props))
            .map_err(|e| perr(path)(e.to_string()))?;
        w.write(&batch).map_err(|e| perr(path)(e.to_string()))?;
        w.close().map_err(|e| perr(path)(e.to_string()))?;
        Ok(())
    })
}

fn i64_col(name: &str, values: Vec<i64>, fields: &mut Vec<Field>, arrays: &mut Vec<ArrayRef>) {
    fields.push(Field::new(name, DataType::Int64, true));
    arrays.push(Arc::new(Int64Array::from(values)));
}

fn f64_col(name: &str, values: Vec<f64>, fields: &mut Vec<Field>, arrays: &mut Vec<ArrayRef>) {
    fields.push(Field::new(name, DataType::Float64, true));
    arrays.push(Arc::new(arrow_array::Float64Array::from(values)));
}

/// A list<double> column (vectors) or list<list<list<double>>> (image stats, shape (3, 1, 1)).
fn stats_col(
    name: &str,
    rows: &[Vec<f64>],
    image: bool,
    fields: &mut Vec<Field>,
    arrays: &mut Vec<ArrayRef>,
) {
    let array: ArrayRef = if image {
        let mut b = ListBuilder::new(ListBuilder::new(ListBuilder::new(Float64Builder::new())));
        for row in rows {
            for v in row {
                b.values().values().values().append_value(*v);
                b.values().values().append(true);
                b.values().append(true);
            }
            b.append(true);
        }
        Arc::new(b.finish())
    } else {
        let mut b = ListBuilder::new(Float64Builder::new());
        for row in rows {
            b.values().append_slice(row);
            b.append(true);
        }
        Arc::new(b.finish())
    };
    fields.push(Field::new(name, array.data_type().clone(), true));
    arrays.push(array);
}

/// Writes the episodes table to `meta/episodes/chunk-000/file-000.parquet`.
pub(crate) fn write_episodes(root: &Path, rows: &[EpisodeRow], info: &DatasetInfo) -> Result<()> {
    let path = root.join("meta/episodes/chunk-000/file-000.parquet");
    let (mut fields, mut arrays) = (Vec::new(), Vec::new());
    i64_col(
        "episode_index",
        rows.iter().map(|r| r.index as i64).collect(),
        &mut fields,
        &mut arrays,
    );
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for r in rows {
        for t in &r.tasks {
            tasks.values().append_value(t);
        }
        tasks.append(true);
    }
    let tasks = tasks.finish();
    fields.push(Field::new("tasks", tasks.data_type().clone(), true));
    arrays.push(Arc::new(tasks));
    i64_col(
        "length",
        rows.iter().map(|r| r.length as i64).collect(),
        &mut fields,
        &mut arrays,
    );
    i64_col(
        "data/chunk_index",
        rows.iter().map(|r| r.data_chunk_file.0 as i64).collect(),
        &mut fields,
        &mut arrays,
    );
    i64_col(
        "data/file_index",
        rows.iter().map(|r| r.data_chunk_file.1 as i64).collect(),
        &mut fields,
        &mut arrays,
    );
    i64_col(
        "dataset_from_index",
        rows.iter().map(|r| r.from_index as i64).collect(),
        &mut fields,
        &mut arrays,
    );
    i64_col(
        "dataset_to_index",
        rows.iter()
            .map(|r| (r.from_index + r.length) as i64)
            .collect(),
        &mut fields,
        &mut arrays,
    );
    for (vi, key) in info.features.video_keys().iter().enumerate() {
        let p = |s: &str| format!("videos/{key}/{s}");
        let v = |r: &EpisodeRow| r.videos.get(vi).cloned();
        i64_col(
            &p("chunk_index"),
            rows.iter()
                .map(|r| v(r).map_or(0, |x| x.1 .0 as i64))
                .collect(),
            &mut fields,
            &mut arrays,
        );
        i64_col(
            &p("file_index"),
            rows.iter()
                .map(|r| v(r).map_or(0, |x| x.1 .1 as i64))
                .collect(),
            &mut fields,
            &mut arrays,
        );
        f64_col(
            &p("from_timestamp"),
            rows.iter().map(|r| v(r).map_or(0.0, |x| x.2)).collect(),
            &mut fields,
            &mut arrays,
        );
        f64_col(
            &p("to_timestamp"),
            rows.iter().map(|r| v(r).map_or(0.0, |x| x.3)).collect(),
            &mut fields,
            &mut arrays,
        );
    }
    for (key, feature) in &info.features.0 {
        let Some(first) = rows.first().and_then(|r| r.stats.get(key)) else {
            continue;
        };
        let image = feature.is_visual();
        let col = |f: &dyn Fn(&FeatureStats) -> Vec<f64>| -> Vec<Vec<f64>> {
            rows.iter()
                .map(|r| r.stats.get(key).map(f).unwrap_or_default())
                .collect()
        };
        let name = |s: &str| format!("stats/{key}/{s}");
        stats_col(
            &name("min"),
            &col(&|s| s.min.clone()),
            image,
            &mut fields,
            &mut arrays,
        );
        stats_col(
            &name("max"),
            &col(&|s| s.max.clone()),
            image,
            &mut fields,
            &mut arrays,
        );
        stats_col(
            &name("mean"),
            &col(&|s| s.mean.clone()),
            image,
            &mut fields,
            &mut arrays,
        );
        stats_col(
            &name("std"),
            &col(&|s| s.std.clone()),
            image,
            &mut fields,
            &mut arrays,
        );
        let mut counts = ListBuilder::new(Int64Builder::new());
        for r in rows {
            counts
                .values()
                .append_value(r.stats.get(key).map_or(0, |s| s.count as i64));
            counts.append(true);
        }
        let counts = counts.finish();
        fields.push(Field::new(name("count"), counts.data_type().clone(), true));
        arrays.push(Arc::new(counts));
        if first.quantiles.is_some() {
            for (qi, (_, q)) in QUANTILES.iter().enumerate() {
                let values = col(&|s| {
                    s.quantiles
                        .as_ref()
                        .and_then(|x| x.get(qi).cloned())
                        .unwrap_or_default()
                });
                stats_col(&name(q), &values, image, &mut fields, &mut arrays);
            }
        }
    }
    i64_col(
        "meta/episodes/chunk_index",
        vec![0; rows.len()],
        &mut fields,
        &mut arrays,
    );
    i64_col(
        "meta/episodes/file_index",
        vec![0; rows.len()],
        &mut fields,
        &mut arrays,
    );
    write_batch(&path, Arc::new(Schema::new(fields)), arrays)
}
