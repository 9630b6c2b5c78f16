//! The result: manifest and outputs in one tar, streamed file to file.

use super::chunks::Work;
use super::view::Manifest;

use super::{Job, JobState, Jobs};
use crate::mesh::export::AtomicFile;
use crate::service::sessions::now_ms;

impl Jobs {
    /// Packs manifest and outputs into `result.tar`, streamed file to file (an output
    /// of several parts: the parts in order, as one file).
    pub(super) fn pack(&self, job: &Job, st: &JobState, work: &Work) -> Result<(), String> {
        let manifest = serde_json::to_vec_pretty(&Manifest {
            job: job.id.to_string(),
            session: &job.spec.session,
            requests: &job.spec.requests,
            outputs: &st.outputs,
        })
        .expect("a manifest serializes");
        let file = self
            .store
            .create_file(job.id, "result.tar")
            .map_err(|e| e.to_string())?;
        let mut b = tar::Builder::new(file);
        append_file(
            &mut b,
            "manifest.json",
            manifest.len() as u64,
            &manifest[..],
        )?;
        for o in &work.outputs {
            let mut parts = Vec::new();
            let mut len = 0;
            for f in work.files(o) {
                let f = self.store.open_file(job.id, f).map_err(|e| e.to_string())?;
                len += f.metadata().map_err(|e| e.to_string())?.len();
                parts.push(f);
            }
            append_file(&mut b, &o.name, len, Concat(parts.into_iter().peekable()))?;
        }
        let file = b.into_inner().map_err(|e| e.to_string())?;
        self.store
            .publish(job.id, "result.tar", file)
            .map_err(|e| e.to_string())?;
        self.store.drop_local_outputs(job.id);
        self.store.remove_chunks(job.id);
        Ok(())
    }
}

/// One file of the result tar (mode 644, stamped now), `len` bytes from `data`.
fn append_file(
    b: &mut tar::Builder<AtomicFile>,
    name: &str,
    len: u64,
    data: impl std::io::Read,
) -> Result<(), String> {
    let mut h = tar::Header::new_gnu();
    h.set_size(len);
    h.set_mode(0o644);
    h.set_mtime(now_ms() / 1000);
    h.set_cksum();
    b.append_data(&mut h, name, data)
        .map_err(|e| format!("result.tar: {name}: {e}"))
}

/// Files read one after the other.
struct Concat<I: Iterator<Item = std::fs::File>>(std::iter::Peekable<I>);

impl<I: Iterator<Item = std::fs::File>> std::io::Read for Concat<I> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        while let Some(f) = self.0.peek_mut() {
            match f.read(buf)? {
                0 if !buf.is_empty() => {
                    self.0.next();
                }
                n => return Ok(n),
            }
        }
        Ok(0)
    }
}
