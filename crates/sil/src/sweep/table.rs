//! The sample table: one row per sample, written as Parquet with the `parquet` crate's column
//! writer (no Arrow), rows streamed out in row groups of [`ROW_GROUP_ROWS`], so memory does
//! not grow with the sample count.
//!
//! Columns, in order: `sample` (int64), `valid` (boolean), `invalid_reason` (string, empty when
//! valid), one optional column per sampled value (double, or string for string choices; null
//! where no entry of it applied), then per controller (`dobc`, `backstepping`) `LAW.pass`
//! (boolean) and `LAW.METRIC` (double, NaN when the metric has no value: no post-fault
//! window, or an invalid sample) for every metric path of docs/scenarios.md.
//!
//! A file's key-value metadata says what it is (`ftquad.sweep.*`: campaign hash and name, the
//! campaign and base scenario texts, sample range, whether it is complete), so `sweep merge`
//! can check a shard and rebuild its campaign. The single-process table and the merged one are
//! written by the same [`TableWriter`] with the same metadata: they are the same bytes.

use crate::batch::LAWS;
use crate::sweep::campaign::{Campaign, Drawn};
use anyhow::{Context, anyhow, bail};
use parquet::basic::{ConvertedType, Repetition, Type as PhysicalType};
use parquet::column::reader::ColumnReader;
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties, WriterVersion};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::Arc;

/// Rows per Parquet row group.
pub const ROW_GROUP_ROWS: usize = 1024;

/// Metadata key prefix.
pub const META: &str = "ftquad.sweep.";

/// Fixed `created_by`, so that the bytes do not depend on the parquet crate's version string.
const CREATED_BY: &str = concat!("ftquad sil sweep ", env!("CARGO_PKG_VERSION"));

/// One sample's outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Sample index.
    pub sample: u64,
    /// The sample's scenario passed validation (and flew).
    pub valid: bool,
    /// Why it did not (empty when valid).
    pub invalid_reason: String,
    /// Sampled values, one per campaign column.
    pub values: Vec<Option<Drawn>>,
    /// Per controller, in [`LAWS`] order: all its criteria passed.
    pub pass: Vec<bool>,
    /// Per controller, every metric of [`scenario::METRIC_PATHS`] in order (NaN: no value).
    pub metrics: Vec<Vec<f64>>,
}

/// The type of one sampled-value column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueType {
    /// Numbers.
    Number,
    /// Strings.
    Text,
}

/// Column types of a campaign's sampled values (string choices are text, all else numbers).
pub fn value_types(c: &Campaign) -> Vec<ValueType> {
    c.columns
        .iter()
        .map(|col| {
            let text = c.vary.iter().filter(|v| &v.column == col).any(|v| {
                matches!(&v.dist, crate::sweep::campaign::Dist::Choice(vals)
                    if vals.iter().any(|x| !matches!(x, toml::Value::Integer(_) | toml::Value::Float(_))))
            });
            if text {
                ValueType::Text
            } else {
                ValueType::Number
            }
        })
        .collect()
}

/// Name of the metric column of `law` (index into [`LAWS`]) and path index `m`.
pub fn metric_column(law: usize, m: usize) -> String {
    format!("{}.{}", LAWS[law].name(), scenario::METRIC_PATHS[m])
}

/// Name of the pass column of `law`.
pub fn pass_column(law: usize) -> String {
    format!("{}.pass", LAWS[law].name())
}

fn prim(name: &str, t: PhysicalType, rep: Repetition, utf8: bool) -> anyhow::Result<Arc<Type>> {
    let mut b = Type::primitive_type_builder(name, t).with_repetition(rep);
    if utf8 {
        b = b.with_converted_type(ConvertedType::UTF8);
    }
    Ok(Arc::new(b.build()?))
}

/// The Parquet schema of a campaign's table.
pub fn schema(c: &Campaign) -> anyhow::Result<Arc<Type>> {
    use PhysicalType as P;
    use Repetition as R;
    let mut fields = vec![
        prim("sample", P::INT64, R::REQUIRED, false)?,
        prim("valid", P::BOOLEAN, R::REQUIRED, false)?,
        prim("invalid_reason", P::BYTE_ARRAY, R::REQUIRED, true)?,
    ];
    for (col, t) in c.columns.iter().zip(value_types(c)) {
        fields.push(match t {
            ValueType::Number => prim(col, P::DOUBLE, R::OPTIONAL, false)?,
            ValueType::Text => prim(col, P::BYTE_ARRAY, R::OPTIONAL, true)?,
        });
    }
    for law in 0..LAWS.len() {
        fields.push(prim(&pass_column(law), P::BOOLEAN, R::REQUIRED, false)?);
        for m in 0..scenario::METRIC_PATHS.len() {
            fields.push(prim(&metric_column(law, m), P::DOUBLE, R::REQUIRED, false)?);
        }
    }
    Ok(Arc::new(
        Type::group_type_builder("sweep")
            .with_fields(fields)
            .build()?,
    ))
}

/// What a table file is: the whole campaign, or one shard of it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TableMeta {
    /// Campaign hash ([`Campaign::hash`]).
    pub hash: String,
    /// First sample index held.
    pub first: u64,
    /// One past the last sample index the file is meant to hold.
    pub end: u64,
    /// `Some((k, n))` for shard k of n.
    pub shard: Option<(u64, u64)>,
    /// Every sample of the range is in the file (false: interrupted).
    pub complete: bool,
    /// Rows in the file.
    pub rows: u64,
    /// The campaign text, its origin, the base scenario text and origin.
    pub campaign_text: String,
    /// Campaign file origin.
    pub campaign_origin: String,
    /// Base scenario text.
    pub base_text: String,
    /// Base scenario origin.
    pub base_origin: String,
}

impl TableMeta {
    /// Metadata of the range `first..end` of `c`.
    pub fn new(c: &Campaign, first: u64, end: u64, shard: Option<(u64, u64)>) -> Self {
        Self {
            hash: c.hash.clone(),
            first,
            end,
            shard,
            complete: false,
            rows: 0,
            campaign_text: c.text.clone(),
            campaign_origin: c.origin.clone(),
            base_text: c.base_text.clone(),
            base_origin: c.base_origin.clone(),
        }
    }

    fn key_values(&self) -> Vec<KeyValue> {
        let mut kv = vec![
            ("campaign_hash", self.hash.clone()),
            ("first", self.first.to_string()),
            ("end", self.end.to_string()),
            ("complete", self.complete.to_string()),
            ("rows", self.rows.to_string()),
            ("campaign_text", self.campaign_text.clone()),
            ("campaign_origin", self.campaign_origin.clone()),
            ("base_text", self.base_text.clone()),
            ("base_origin", self.base_origin.clone()),
        ];
        if let Some((k, n)) = self.shard {
            kv.push(("shard", format!("{k}/{n}")));
        }
        kv.into_iter()
            .map(|(k, v)| KeyValue::new(format!("{META}{k}"), v))
            .collect()
    }

    fn from_key_values(kv: &[KeyValue]) -> anyhow::Result<Self> {
        let map: BTreeMap<&str, &str> = kv
            .iter()
            .filter_map(|k| {
                Some((
                    k.key.strip_prefix(META)?,
                    k.value.as_deref().unwrap_or_default(),
                ))
            })
            .collect();
        let get = |k: &str| {
            map.get(k)
                .copied()
                .ok_or_else(|| anyhow!("not a sweep table: no `{META}{k}` metadata"))
        };
        let num = |k: &str| -> anyhow::Result<u64> {
            get(k)?
                .parse()
                .map_err(|_| anyhow!("metadata `{META}{k}` is not a number"))
        };
        let shard = match map.get("shard") {
            None => None,
            Some(s) => {
                let (k, n) = s
                    .split_once('/')
                    .and_then(|(k, n)| Some((k.parse().ok()?, n.parse().ok()?)))
                    .ok_or_else(|| anyhow!("metadata `{META}shard` is not K/N: {s}"))?;
                Some((k, n))
            }
        };
        Ok(Self {
            hash: get("campaign_hash")?.to_owned(),
            first: num("first")?,
            end: num("end")?,
            shard,
            complete: get("complete")? == "true",
            rows: num("rows")?,
            campaign_text: get("campaign_text")?.to_owned(),
            campaign_origin: get("campaign_origin")?.to_owned(),
            base_text: get("base_text")?.to_owned(),
            base_origin: get("base_origin")?.to_owned(),
        })
    }
}

/// Streams rows into a Parquet file, in row groups of [`ROW_GROUP_ROWS`]. Rows must come in
/// sample order. The file is written under a temporary name and renamed on [`finish`], so a
/// killed writer never leaves a half file under the final name.
///
/// [`finish`]: TableWriter::finish
pub struct TableWriter {
    writer: Option<SerializedFileWriter<BufWriter<File>>>,
    types: Vec<ValueType>,
    buffer: Vec<Row>,
    meta: TableMeta,
    schema: Arc<Type>,
    tmp: std::path::PathBuf,
    path: std::path::PathBuf,
    next: u64,
}

impl std::fmt::Debug for TableWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TableWriter")
            .field("path", &self.path)
            .field("rows", &self.meta.rows)
            .finish()
    }
}

fn properties() -> Arc<WriterProperties> {
    Arc::new(
        WriterProperties::builder()
            .set_writer_version(WriterVersion::PARQUET_1_0)
            .set_created_by(CREATED_BY.to_owned())
            .set_statistics_enabled(EnabledStatistics::Chunk)
            .set_dictionary_enabled(false)
            .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
            .build(),
    )
}

impl TableWriter {
    /// Starts a table at `path` for `campaign`'s range in `meta`.
    pub fn create(path: &Path, campaign: &Campaign, meta: TableMeta) -> anyhow::Result<Self> {
        let tmp = path.with_extension("parquet.partial");
        let file = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let schema = schema(campaign)?;
        let writer = SerializedFileWriter::new(BufWriter::new(file), schema.clone(), properties())?;
        Ok(Self {
            writer: Some(writer),
            types: value_types(campaign),
            buffer: Vec::with_capacity(ROW_GROUP_ROWS),
            next: meta.first,
            meta,
            schema,
            tmp,
            path: path.to_owned(),
        })
    }

    /// Appends one row (the next sample in order).
    pub fn push(&mut self, row: Row) -> anyhow::Result<()> {
        if row.sample != self.next {
            bail!(
                "row of sample {} out of order (expected {})",
                row.sample,
                self.next
            );
        }
        self.next += 1;
        self.buffer.push(row);
        if self.buffer.len() == ROW_GROUP_ROWS {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> anyhow::Result<()> {
        if self.buffer.is_empty() {
            return Ok(());
        }
        let rows = std::mem::take(&mut self.buffer);
        let writer = self
            .writer
            .as_mut()
            .ok_or_else(|| anyhow!("table writer already finished"))?;
        let mut rg = writer.next_row_group()?;
        macro_rules! next {
            () => {
                rg.next_column()?
                    .ok_or_else(|| anyhow!("the schema has fewer columns than a row"))?
            };
        }
        {
            let mut c = next!();
            let v: Vec<i64> = rows.iter().map(|r| r.sample as i64).collect();
            c.typed::<Int64Type>().write_batch(&v, None, None)?;
            c.close()?;
            let mut c = next!();
            let v: Vec<bool> = rows.iter().map(|r| r.valid).collect();
            c.typed::<BoolType>().write_batch(&v, None, None)?;
            c.close()?;
            let mut c = next!();
            let v: Vec<ByteArray> = rows
                .iter()
                .map(|r| ByteArray::from(r.invalid_reason.as_str()))
                .collect();
            c.typed::<ByteArrayType>().write_batch(&v, None, None)?;
            c.close()?;
        }
        for (j, t) in self.types.iter().enumerate() {
            let mut c = next!();
            let def: Vec<i16> = rows
                .iter()
                .map(|r| i16::from(r.values.get(j).is_some_and(Option::is_some)))
                .collect();
            match t {
                ValueType::Number => {
                    let v: Vec<f64> = rows
                        .iter()
                        .filter_map(|r| match r.values.get(j) {
                            Some(Some(Drawn::Number(x))) => Some(*x),
                            _ => None,
                        })
                        .collect();
                    c.typed::<DoubleType>().write_batch(&v, Some(&def), None)?;
                }
                ValueType::Text => {
                    let v: Vec<ByteArray> = rows
                        .iter()
                        .filter_map(|r| match r.values.get(j) {
                            Some(Some(Drawn::Text(s))) => Some(ByteArray::from(s.as_str())),
                            Some(Some(Drawn::Number(x))) => {
                                Some(ByteArray::from(x.to_string().as_str()))
                            }
                            _ => None,
                        })
                        .collect();
                    c.typed::<ByteArrayType>()
                        .write_batch(&v, Some(&def), None)?;
                }
            }
            c.close()?;
        }
        for law in 0..LAWS.len() {
            let mut c = next!();
            let v: Vec<bool> = rows.iter().map(|r| r.pass[law]).collect();
            c.typed::<BoolType>().write_batch(&v, None, None)?;
            c.close()?;
            for m in 0..scenario::METRIC_PATHS.len() {
                let mut c = next!();
                let v: Vec<f64> = rows.iter().map(|r| r.metrics[law][m]).collect();
                c.typed::<DoubleType>().write_batch(&v, None, None)?;
                c.close()?;
            }
        }
        rg.close()?;
        self.meta.rows += rows.len() as u64;
        Ok(())
    }

    /// Writes the last row group and the footer (with `complete` = every sample of the range
    /// is in), and renames the file into place. Returns the metadata written.
    pub fn finish(mut self) -> anyhow::Result<TableMeta> {
        self.flush()?;
        self.meta.complete = self.next == self.meta.end;
        let mut writer = self
            .writer
            .take()
            .ok_or_else(|| anyhow!("table writer already finished"))?;
        // The key-value metadata goes into the footer, now that rows and complete are known.
        for kv in self.meta.key_values() {
            writer.append_key_value_metadata(kv);
        }
        let inner = writer.into_inner()?;
        inner
            .into_inner()
            .map_err(|e| anyhow!("flushing {}: {}", self.tmp.display(), e.error()))?
            .sync_all()?;
        std::fs::rename(&self.tmp, &self.path)
            .with_context(|| format!("renaming {} into place", self.tmp.display()))?;
        let _ = &self.schema;
        Ok(self.meta)
    }
}

/// A table file opened for reading.
pub struct TableReader {
    reader: SerializedFileReader<File>,
    /// What the file says it is.
    pub meta: TableMeta,
}

impl std::fmt::Debug for TableReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TableReader")
            .field("meta", &self.meta)
            .finish()
    }
}

impl TableReader {
    /// Opens `path` and reads its metadata (an error for anything that is not a complete
    /// Parquet file written by `sil sweep`).
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let reader = SerializedFileReader::new(file)
            .map_err(|e| anyhow!("not a readable Parquet file: {e}"))?;
        let kv = reader
            .metadata()
            .file_metadata()
            .key_value_metadata()
            .cloned()
            .unwrap_or_default();
        // `finish` appends the final values after the initial ones: the last of each key wins.
        let mut last: BTreeMap<String, KeyValue> = BTreeMap::new();
        for k in kv {
            last.insert(k.key.clone(), k);
        }
        let kv: Vec<KeyValue> = last.into_values().collect();
        let meta = TableMeta::from_key_values(&kv)?;
        let rows = reader.metadata().file_metadata().num_rows();
        if rows < 0 || rows as u64 != meta.rows {
            bail!("metadata says {} rows, the file holds {rows}", meta.rows);
        }
        Ok(Self { reader, meta })
    }

    fn column_index(&self, name: &str) -> anyhow::Result<usize> {
        let schema = self.reader.metadata().file_metadata().schema_descr();
        (0..schema.num_columns())
            .find(|&i| schema.column(i).name() == name)
            .ok_or_else(|| anyhow!("no column `{name}`"))
    }

    /// Every cell of column `name` (`None` where null), in row order.
    fn cells(&self, name: &str) -> anyhow::Result<Vec<Option<Cell>>> {
        let i = self.column_index(name)?;
        let mut out = Vec::new();
        for g in 0..self.reader.num_row_groups() {
            let rg = self.reader.get_row_group(g)?;
            let n = rg.metadata().num_rows() as usize;
            let (def, col) = read_column(rg.get_column_reader(i)?, n)?;
            let mut values = col.into_iter();
            for k in 0..n {
                let present = def.as_ref().is_none_or(|d| d[k] > 0);
                out.push(if present { values.next() } else { None });
            }
        }
        Ok(out)
    }

    /// Every value of a double column (`None` where null), in row order.
    pub fn doubles(&self, name: &str) -> anyhow::Result<Vec<Option<f64>>> {
        self.cells(name)?
            .into_iter()
            .map(|c| match c {
                None => Ok(None),
                Some(Cell::F64(x)) => Ok(Some(x)),
                Some(_) => Err(anyhow!("column `{name}` is not of doubles")),
            })
            .collect()
    }

    /// Every value of a boolean column, in row order.
    pub fn bools(&self, name: &str) -> anyhow::Result<Vec<bool>> {
        let i = self.column_index(name)?;
        let mut out = Vec::new();
        for g in 0..self.reader.num_row_groups() {
            let rg = self.reader.get_row_group(g)?;
            let n = rg.metadata().num_rows() as usize;
            let ColumnReader::BoolColumnReader(mut r) = rg.get_column_reader(i)? else {
                bail!("column `{name}` is not boolean");
            };
            let mut vals = Vec::new();
            while vals.len() < n {
                let (records, _, _) = r.read_records(n - vals.len(), None, None, &mut vals)?;
                if records == 0 {
                    break;
                }
            }
            out.extend(vals);
        }
        Ok(out)
    }

    /// Every value of a string column (`None` where null), in row order.
    pub fn strings(&self, name: &str) -> anyhow::Result<Vec<Option<String>>> {
        self.cells(name)?
            .into_iter()
            .map(|c| match c {
                None => Ok(None),
                Some(Cell::Bytes(s)) => Ok(Some(s)),
                Some(_) => Err(anyhow!("column `{name}` is not of strings")),
            })
            .collect()
    }

    /// Sample indices, in row order.
    pub fn samples(&self) -> anyhow::Result<Vec<u64>> {
        let i = self.column_index("sample")?;
        let mut out = Vec::new();
        for g in 0..self.reader.num_row_groups() {
            let rg = self.reader.get_row_group(g)?;
            let n = rg.metadata().num_rows() as usize;
            let ColumnReader::Int64ColumnReader(mut r) = rg.get_column_reader(i)? else {
                bail!("column `sample` is not int64");
            };
            let mut vals = Vec::new();
            while vals.len() < n {
                let (records, _, _) = r.read_records(n - vals.len(), None, None, &mut vals)?;
                if records == 0 {
                    break;
                }
            }
            out.extend(vals.into_iter().map(|v| v as u64));
        }
        Ok(out)
    }

    /// The rows of row group `g`, rebuilt (for merging shards a row group at a time).
    pub fn row_group_rows(&self, g: usize, campaign: &Campaign) -> anyhow::Result<Vec<Row>> {
        // A row group is ROW_GROUP_ROWS rows: reading whole columns of the file here would
        // grow with the shard, so read this group's columns only.
        let rg = self.reader.get_row_group(g)?;
        let n = rg.metadata().num_rows() as usize;
        let schema = self.reader.metadata().file_metadata().schema_descr();
        let names: Vec<String> = (0..schema.num_columns())
            .map(|i| schema.column(i).name().to_owned())
            .collect();
        let expected = schema_names(campaign)?;
        if names != expected {
            bail!("its columns are not those of the campaign");
        }
        let mut rows: Vec<Row> = (0..n)
            .map(|_| Row {
                sample: 0,
                valid: false,
                invalid_reason: String::new(),
                values: vec![None; campaign.columns.len()],
                pass: vec![false; LAWS.len()],
                metrics: vec![vec![f64::NAN; scenario::METRIC_PATHS.len()]; LAWS.len()],
            })
            .collect();
        let types = value_types(campaign);
        for (i, name) in names.iter().enumerate() {
            let reader = rg.get_column_reader(i)?;
            let (def, col) = read_column(reader, n)?;
            let present = |k: usize| def.as_ref().is_none_or(|d| d[k] > 0);
            let mut it = col.into_iter();
            for (k, row) in rows.iter_mut().enumerate() {
                let v = if present(k) { it.next() } else { None };
                match (i, v) {
                    (0, Some(Cell::I64(x))) => row.sample = x as u64,
                    (1, Some(Cell::Bool(b))) => row.valid = b,
                    (2, Some(Cell::Bytes(s))) => row.invalid_reason = s,
                    (i, v) if i < 3 + types.len() => {
                        row.values[i - 3] = match v {
                            None => None,
                            Some(Cell::F64(x)) => Some(Drawn::Number(x)),
                            Some(Cell::Bytes(s)) => Some(Drawn::Text(s)),
                            Some(_) => bail!("column `{name}` has the wrong type"),
                        }
                    }
                    (i, Some(cell)) => {
                        let j = i - 3 - types.len();
                        let per_law = 1 + scenario::METRIC_PATHS.len();
                        let (law, within) = (j / per_law, j % per_law);
                        match (within, cell) {
                            (0, Cell::Bool(b)) => row.pass[law] = b,
                            (m, Cell::F64(x)) if m > 0 => row.metrics[law][m - 1] = x,
                            _ => bail!("column `{name}` has the wrong type"),
                        }
                    }
                    _ => bail!("column `{name}` has a null where none may be"),
                }
            }
        }
        Ok(rows)
    }

    /// Number of row groups.
    pub fn row_groups(&self) -> usize {
        self.reader.num_row_groups()
    }
}

/// Column names of a campaign's table, in order.
pub fn schema_names(c: &Campaign) -> anyhow::Result<Vec<String>> {
    Ok(schema(c)?
        .get_fields()
        .iter()
        .map(|f| f.name().to_owned())
        .collect())
}

enum Cell {
    I64(i64),
    Bool(bool),
    F64(f64),
    Bytes(String),
}

fn read_column(reader: ColumnReader, n: usize) -> anyhow::Result<(Option<Vec<i16>>, Vec<Cell>)> {
    macro_rules! read {
        ($r:expr, $map:expr) => {{
            let mut r = $r;
            let (mut def, mut vals) = (Vec::new(), Vec::new());
            let mut got = 0;
            while got < n {
                let (records, _, _) = r.read_records(n - got, Some(&mut def), None, &mut vals)?;
                if records == 0 {
                    break;
                }
                got += records;
            }
            if got != n {
                bail!("a column chunk holds {got} of its {n} rows");
            }
            let def = (def.len() == n).then_some(def);
            (def, vals.into_iter().map($map).collect())
        }};
    }
    Ok(match reader {
        ColumnReader::Int64ColumnReader(r) => read!(r, Cell::I64),
        ColumnReader::BoolColumnReader(r) => read!(r, Cell::Bool),
        ColumnReader::DoubleColumnReader(r) => read!(r, Cell::F64),
        ColumnReader::ByteArrayColumnReader(r) => read!(r, |b: ByteArray| Cell::Bytes(
            String::from_utf8_lossy(b.data()).into_owned()
        )),
        _ => bail!("unexpected column type"),
    })
}
