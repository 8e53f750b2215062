//! Writing and reading dataset MCAP files.
//!
//! [`DatasetWriter`] writes a chunked, zstd-compressed MCAP file with the three channels of
//! [`super::records`], each with its JSON Schema. It writes to a temporary file beside the
//! target and renames it over the target in [`DatasetWriter::finish`], so a reader never
//! sees a partial file; dropped without `finish` (an error on the way), it still closes the
//! MCAP file and then removes it. Compression runs on the calling thread, so the bytes do
//! not depend on the machine's core count.
//!
//! [`read_dataset`] streams a file with [`mcap::io::MessageReader`] (memory grows with the
//! largest chunk, not the file) and validates every message.

use super::records::{
    cloud_schema, decode_cloud, decode_grasp, decode_meta, default_object_block, encode_cloud,
    encode_grasp, grasp_schema, meta_schema, CloudRecord, Dataset, DatasetGrasp, RecordError,
    CLOUDS_TOPIC, CLOUD_SCHEMA_NAME, GRASPS_TOPIC, GRASP_SCHEMA_NAME, META_SCHEMA_NAME, META_TOPIC,
};
use super::DatasetError;
use crate::grasp::json::ObjectRecord;
use mcap::records::MessageHeader;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};

use super::mcap_check::{check_records, MAX_RECORD_BYTES};
/// Target size of an uncompressed chunk, bytes.
const CHUNK_SIZE: u64 = 1 << 20;
/// Nanoseconds between the log times of consecutive clouds.
const CLOUD_PERIOD_NS: u64 = 1_000_000_000;

pub use crate::atomic_file::temp_path_beside;

/// Writer of a dataset file (module docs). Typical use: `new`, `write_meta`, one
/// `write_cloud` per (object, rest pose), `write_grasp` per grasp, `finish`.
pub struct DatasetWriter {
    path: PathBuf,
    tmp: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    meta_channel: u16,
    cloud_channel: u16,
    grasp_channel: u16,
    sequence: u32,
    objects: HashMap<u32, ObjectRecord>,
    grasps_per_cloud: HashMap<u32, u64>,
}

impl DatasetWriter {
    /// Starts a dataset at `path`: creates the temporary file beside it (so an unwritable
    /// folder fails here) and registers the schemas and channels.
    pub fn new(path: &Path) -> Result<Self, DatasetError> {
        let tmp = temp_path_beside(path);
        let io = |source| DatasetError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(io)?;
        let mut this = Self {
            path: path.to_path_buf(),
            tmp,
            writer: None,
            meta_channel: 0,
            cloud_channel: 0,
            grasp_channel: 0,
            sequence: 0,
            objects: HashMap::new(),
            grasps_per_cloud: HashMap::new(),
        };
        let mcap_err = |source| DatasetError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .chunk_size(Some(CHUNK_SIZE))
            .profile("")
            .create(BufWriter::new(file))
            .map_err(mcap_err)?;
        let none = BTreeMap::new();
        let channel = |w: &mut mcap::Writer<_>, name, schema: serde_json::Value, topic| {
            let data = serde_json::to_vec(&schema).expect("schemas serialise");
            let id = w.add_schema(name, "jsonschema", &data)?;
            w.add_channel(id, topic, "json", &none)
        };
        this.meta_channel =
            channel(&mut w, META_SCHEMA_NAME, meta_schema(), META_TOPIC).map_err(mcap_err)?;
        this.cloud_channel =
            channel(&mut w, CLOUD_SCHEMA_NAME, cloud_schema(), CLOUDS_TOPIC).map_err(mcap_err)?;
        this.grasp_channel =
            channel(&mut w, GRASP_SCHEMA_NAME, grasp_schema(), GRASPS_TOPIC).map_err(mcap_err)?;
        this.writer = Some(w);
        Ok(this)
    }

    fn write(&mut self, channel: u16, log_time: u64, data: &[u8]) -> Result<(), DatasetError> {
        let header = MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time,
            publish_time: log_time,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let path = &self.path;
        self.writer
            .as_mut()
            .expect("writer is open until finish")
            .write_to_known_channel(&header, data)
            .map_err(|source| DatasetError::Mcap {
                path: path.clone(),
                source,
            })
    }

    fn invalid(&self, message: String) -> DatasetError {
        DatasetError::Invalid {
            path: self.path.clone(),
            message,
        }
    }

    fn record_error(&self, context: Option<String>, error: RecordError) -> DatasetError {
        DatasetError::Record {
            path: self.path.clone(),
            context,
            error,
        }
    }

    /// Writes the `/meta` message (a JSON object).
    pub fn write_meta(&mut self, meta: &serde_json::Value) -> Result<(), DatasetError> {
        if !meta.is_object() {
            return Err(self.invalid("/meta must be a JSON object".into()));
        }
        let data = serde_json::to_vec(meta).map_err(|e| self.invalid(e.to_string()))?;
        self.write(self.meta_channel, 0, &data)
    }

    /// Writes a cloud; grasps of this `cloud_id` get [`default_object_block`] as their
    /// object block (see [`DatasetWriter::write_cloud_with_object`]).
    pub fn write_cloud(&mut self, cloud: &CloudRecord) -> Result<(), DatasetError> {
        let object = default_object_block(&cloud.object);
        self.write_cloud_with_object(cloud, &object)
    }

    /// Writes a cloud and records `object` (mesh and world pose of this rest pose) as the
    /// object block of the grasps on it.
    pub fn write_cloud_with_object(
        &mut self,
        cloud: &CloudRecord,
        object: &ObjectRecord,
    ) -> Result<(), DatasetError> {
        if self.objects.contains_key(&cloud.cloud_id) {
            return Err(self.invalid(format!("cloud {} written twice", cloud.cloud_id)));
        }
        let data = encode_cloud(cloud).map_err(|error| self.record_error(None, error))?;
        self.write(
            self.cloud_channel,
            cloud.cloud_id as u64 * CLOUD_PERIOD_NS,
            &data,
        )?;
        self.objects.insert(cloud.cloud_id, object.clone());
        Ok(())
    }

    /// Writes a grasp, with the object block recorded for its cloud (or
    /// [`default_object_block`] when its cloud was not written).
    pub fn write_grasp(&mut self, grasp: &DatasetGrasp) -> Result<(), DatasetError> {
        let object = self
            .objects
            .get(&grasp.cloud_id)
            .cloned()
            .unwrap_or_else(|| default_object_block(&grasp.object));
        let data = encode_grasp(grasp, &object).map_err(|error| {
            self.record_error(Some(format!("grasp on cloud {}", grasp.cloud_id)), error)
        })?;
        self.write_grasp_bytes(grasp.cloud_id, &data)
    }

    /// Writes an already encoded `/grasps` message (bytes from
    /// [`super::records::encode_grasp`]) on cloud `cloud_id`.
    pub fn write_grasp_bytes(&mut self, cloud_id: u32, data: &[u8]) -> Result<(), DatasetError> {
        let n = self.grasps_per_cloud.entry(cloud_id).or_insert(0);
        let log_time = cloud_id as u64 * CLOUD_PERIOD_NS + 1 + *n;
        *n += 1;
        self.write(self.grasp_channel, log_time, data)
    }

    /// Adds a JSON channel on `topic` with JSON Schema `schema` named `schema_name`; returns
    /// its id for [`DatasetWriter::write_json`]. Readers of the dataset skip such channels.
    pub fn add_json_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &serde_json::Value,
    ) -> Result<u16, DatasetError> {
        let path = self.path.clone();
        let data = serde_json::to_vec(schema).map_err(|e| self.invalid(e.to_string()))?;
        let w = self.writer.as_mut().expect("writer is open until finish");
        let mcap_err = |source| DatasetError::Mcap {
            path: path.clone(),
            source,
        };
        let id = w
            .add_schema(schema_name, "jsonschema", &data)
            .map_err(&mcap_err)?;
        w.add_channel(id, topic, "json", &BTreeMap::new())
            .map_err(mcap_err)
    }

    /// Writes JSON bytes on a channel from [`DatasetWriter::add_json_channel`].
    pub fn write_json(
        &mut self,
        channel: u16,
        log_time: u64,
        data: &[u8],
    ) -> Result<(), DatasetError> {
        self.write(channel, log_time, data)
    }

    /// Finishes the MCAP file (summary, footer), syncs it and renames it over the target.
    pub fn finish(mut self) -> Result<(), DatasetError> {
        let path = self.path.clone();
        let mut w = self.writer.take().expect("writer is open until finish");
        let result = (|| {
            w.finish().map_err(|source| DatasetError::Mcap {
                path: path.clone(),
                source,
            })?;
            let file = w.into_inner().into_inner().map_err(|e| DatasetError::Io {
                path: path.clone(),
                source: e.into_error(),
            })?;
            let io = |source| DatasetError::Io {
                path: path.clone(),
                source,
            };
            file.sync_all().map_err(io)?;
            drop(file);
            std::fs::rename(&self.tmp, &path).map_err(io)
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        result
    }
}

impl Drop for DatasetWriter {
    fn drop(&mut self) {
        // Not finished: close the MCAP file properly, then remove it (the target is untouched).
        if let Some(w) = self.writer.take() {
            drop(w);
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Reads a gen_dataset MCAP file, streamed with [`mcap::io::MessageReader`]. Every message is
/// validated; every error names the file and, for a bad message, its channel and index.
/// Channels other than the three of the dataset are skipped.
pub fn read_dataset(path: &Path) -> Result<Dataset, DatasetError> {
    let open = || {
        File::open(path)
            .map(BufReader::new)
            .map_err(|source| DatasetError::Io {
                path: path.to_path_buf(),
                source,
            })
    };
    check_records(open()?, path)?;
    read_checked(open()?, path)
}

/// [`read_dataset`] from bytes in memory; `path` only labels errors.
pub fn read_dataset_from(bytes: &[u8], path: &Path) -> Result<Dataset, DatasetError> {
    check_records(bytes, path)?;
    read_checked(bytes, path)
}

/// The options every reader of our MCAP files uses: a record's length is bounded before a
/// buffer is sized from it, and a chunk's CRC is verified before its records are parsed.
pub(crate) fn reader_options() -> mcap::sans_io::LinearReaderOptions {
    mcap::sans_io::LinearReaderOptions::default()
        .with_record_length_limit(MAX_RECORD_BYTES)
        .with_prevalidate_chunk_crcs(true)
}

/// Reads a stream that [`check_records`] accepted.
fn read_checked(reader: impl std::io::Read, path: &Path) -> Result<Dataset, DatasetError> {
    let invalid = |message: String| DatasetError::Invalid {
        path: path.to_path_buf(),
        message,
    };
    let record = |context: String| {
        move |error| DatasetError::Record {
            path: path.to_path_buf(),
            context: Some(context),
            error,
        }
    };
    let mut meta = None;
    let mut clouds: Vec<CloudRecord> = Vec::new();
    let mut grasps = Vec::new();
    for message in mcap::io::MessageReader::new_with_options(reader, reader_options()) {
        let message = message.map_err(|source| DatasetError::Mcap {
            path: path.to_path_buf(),
            source,
        })?;
        let topic = message.channel.topic.as_str();
        if ![META_TOPIC, CLOUDS_TOPIC, GRASPS_TOPIC].contains(&topic) {
            continue;
        }
        if message.channel.message_encoding != "json" {
            return Err(invalid(format!(
                "channel {topic} has message encoding `{}`, expected `json`",
                message.channel.message_encoding
            )));
        }
        match topic {
            META_TOPIC => {
                if meta.is_some() {
                    return Err(invalid("more than one /meta message".into()));
                }
                let m = decode_meta(&message.data).map_err(record("/meta".into()))?;
                // A shard keeps its grasps in per-unit messages; read as a dataset it would
                // look empty.
                if m["schema"] == super::units::SHARD_SCHEMA {
                    return Err(invalid(
                        "this is one shard of a `gen_dataset --shard K/N` run, not a dataset: \
                         combine all N shard files with `gen_dataset merge --out FILE SHARD...` \
                         and give FILE"
                            .into(),
                    ));
                }
                meta = Some(m);
            }
            CLOUDS_TOPIC => {
                let c = decode_cloud(&message.data)
                    .map_err(record(format!("/clouds message {}", clouds.len())))?;
                if clouds.iter().any(|o| o.cloud_id == c.cloud_id) {
                    return Err(invalid(format!("cloud id {} appears twice", c.cloud_id)));
                }
                clouds.push(c);
            }
            _ => {
                let (g, _) = decode_grasp(&message.data)
                    .map_err(record(format!("/grasps message {}", grasps.len())))?;
                grasps.push(g);
            }
        }
    }
    let meta = meta.ok_or_else(|| {
        invalid("no /meta message: not a dataset written by gen_dataset or DatasetWriter".into())
    })?;
    let by_id: std::collections::HashMap<u32, &CloudRecord> =
        clouds.iter().map(|c| (c.cloud_id, c)).collect();
    for (i, g) in grasps.iter().enumerate() {
        for id in std::iter::once(g.cloud_id).chain(g.view_clouds.iter().copied()) {
            let c = by_id.get(&id).ok_or_else(|| {
                invalid(format!(
                    "/grasps message {i} refers to cloud {id}, which is not in the file"
                ))
            })?;
            if c.object != g.object || c.rest_pose != g.rest_pose {
                return Err(invalid(format!(
                    "/grasps message {i} is on {} rest pose {} but its cloud {} is {} rest pose {}",
                    g.object, g.rest_pose, c.cloud_id, c.object, c.rest_pose
                )));
            }
        }
    }
    Ok(Dataset {
        meta,
        clouds,
        grasps,
    })
}
