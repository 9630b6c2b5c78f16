//! Reading glTF accessors with every byte range checked first (an accessor that
//! claims more than its buffer view holds is an error, never a panic or a huge
//! allocation). Handles strides, normalized integers and sparse substitution.

use gltf::accessor::{DataType, Dimensions};

use super::container::GltfData;
use super::ImportError;

fn component_size(t: DataType) -> usize {
    match t {
        DataType::I8 | DataType::U8 => 1,
        DataType::I16 | DataType::U16 => 2,
        DataType::U32 | DataType::F32 => 4,
    }
}

fn dims(d: Dimensions) -> usize {
    match d {
        Dimensions::Scalar => 1,
        Dimensions::Vec2 => 2,
        Dimensions::Vec3 => 3,
        Dimensions::Vec4 => 4,
        Dimensions::Mat2 => 4,
        Dimensions::Mat3 => 9,
        Dimensions::Mat4 => 16,
    }
}

/// Reads one component at `b` as f64 (normalized integers mapped to [0,1] / [-1,1]).
fn read_component(b: &[u8], t: DataType, normalized: bool) -> f64 {
    match t {
        DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        DataType::U16 => {
            let v = u16::from_le_bytes([b[0], b[1]]) as f64;
            if normalized {
                v / 65535.0
            } else {
                v
            }
        }
        DataType::I16 => {
            let v = i16::from_le_bytes([b[0], b[1]]) as f64;
            if normalized {
                (v / 32767.0).max(-1.0)
            } else {
                v
            }
        }
        DataType::U8 => {
            let v = b[0] as f64;
            if normalized {
                v / 255.0
            } else {
                v
            }
        }
        DataType::I8 => {
            let v = b[0] as i8 as f64;
            if normalized {
                (v / 127.0).max(-1.0)
            } else {
                v
            }
        }
    }
}

/// Where an accessor's elements lie inside its buffer view.
struct Span {
    /// Byte offset of the first element inside the view.
    offset: usize,
    count: usize,
    /// Bytes per element.
    elem: usize,
    /// Bytes from one element to the next.
    stride: usize,
}

/// The bytes of `span` in `view`, checked against the view and the buffer.
fn strided<'d>(
    file: &str,
    accessor: usize,
    data: &'d GltfData,
    view: &gltf::buffer::View,
    span: Span,
    what: &str,
) -> Result<&'d [u8], ImportError> {
    let Span {
        offset,
        count,
        elem,
        stride,
    } = span;
    let aerr = |w: String| ImportError::Accessor {
        file: file.to_string(),
        accessor,
        what: w,
    };
    let buffer = &data.buffers[view.buffer().index()];
    let view_end = view.offset().checked_add(view.length());
    if view_end.is_none_or(|e| e > buffer.len()) {
        return Err(aerr(format!(
            "buffer view {} spans bytes {}..{} but buffer {} has {} bytes",
            view.index(),
            view.offset(),
            view.offset() as u128 + view.length() as u128,
            view.buffer().index(),
            buffer.len()
        )));
    }
    let view_bytes = &buffer[view.offset()..view.offset() + view.length()];
    if count == 0 {
        return Ok(&view_bytes[..0]);
    }
    if stride < elem {
        return Err(aerr(format!(
            "{what}: byteStride {stride} is smaller than the element size {elem}"
        )));
    }
    // u128: a lying count cannot overflow the check.
    let need = offset as u128 + stride as u128 * (count as u128 - 1) + elem as u128;
    if need > view_bytes.len() as u128 {
        return Err(aerr(format!(
            "{what}: {count} elements need {need} bytes from offset {offset} but buffer view {} has {}",
            view.index(),
            view_bytes.len()
        )));
    }
    Ok(&view_bytes[offset..offset + stride * (count - 1) + elem])
}

/// Reads an accessor as `count × components` f64 values, row per element.
/// `expect` lists the accepted dimensions; `what` names the use in errors.
pub(crate) fn read_f64(
    file: &str,
    data: &GltfData,
    acc: &gltf::Accessor,
    expect: &[Dimensions],
    what: &str,
) -> Result<Vec<f64>, ImportError> {
    let aerr = |w: String| ImportError::Accessor {
        file: file.to_string(),
        accessor: acc.index(),
        what: w,
    };
    if !expect.contains(&acc.dimensions()) {
        return Err(aerr(format!(
            "{what}: type {:?}, expected one of {expect:?}",
            acc.dimensions()
        )));
    }
    let n = dims(acc.dimensions());
    let csize = component_size(acc.data_type());
    if matches!(acc.dimensions(), Dimensions::Mat2 | Dimensions::Mat3) && csize < 4 {
        return Err(aerr(format!(
            "{what}: column-padded small-integer matrices are not supported"
        )));
    }
    let elem = n * csize;
    let count = acc.count();
    let mut out = match acc.view() {
        Some(view) => {
            let stride = view.stride().unwrap_or(elem);
            let span = Span {
                offset: acc.offset(),
                count,
                elem,
                stride,
            };
            let bytes = strided(file, acc.index(), data, &view, span, what)?;
            let mut out = Vec::with_capacity(count * n);
            for i in 0..count {
                let e = &bytes[i * stride..i * stride + elem];
                for c in 0..n {
                    out.push(read_component(
                        &e[c * csize..],
                        acc.data_type(),
                        acc.normalized(),
                    ));
                }
            }
            out
        }
        None => {
            // No view: all zeros, then the sparse values. Nothing in the file bounds
            // such a count, so it is capped by the file's own size (16 elements per
            // byte of buffer data): a lying count cannot allocate gigabytes.
            let total: usize = data.buffers.iter().map(Vec::len).sum();
            if acc.sparse().is_none() {
                return Err(aerr(format!(
                    "{what}: {count} elements with neither a buffer view nor sparse data"
                )));
            }
            if count > 16 * total + 1024 {
                return Err(aerr(format!(
                    "{what}: {count} elements with no buffer view is implausible for {total} bytes of buffer data"
                )));
            }
            vec![0.0; count * n]
        }
    };
    if let Some(sparse) = acc.sparse() {
        apply_sparse(file, data, acc, &sparse, &mut out)?;
    }
    Ok(out)
}

/// Overwrites the elements a sparse accessor lists with its values.
fn apply_sparse(
    file: &str,
    data: &GltfData,
    acc: &gltf::Accessor,
    sparse: &gltf::accessor::sparse::Sparse,
    out: &mut [f64],
) -> Result<(), ImportError> {
    let n = dims(acc.dimensions());
    let csize = component_size(acc.data_type());
    let elem = n * csize;
    let count = acc.count();
    let aerr = |w: String| ImportError::Accessor {
        file: file.to_string(),
        accessor: acc.index(),
        what: w,
    };
    let sc = sparse.count();
    let idx = sparse.indices();
    let (itype, isize) = match idx.index_type() {
        gltf::accessor::sparse::IndexType::U8 => (DataType::U8, 1),
        gltf::accessor::sparse::IndexType::U16 => (DataType::U16, 2),
        gltf::accessor::sparse::IndexType::U32 => (DataType::U32, 4),
    };
    let ispan = Span {
        offset: idx.offset(),
        count: sc,
        elem: isize,
        stride: isize,
    };
    let ibytes = strided(
        file,
        acc.index(),
        data,
        &idx.view(),
        ispan,
        "sparse indices",
    )?;
    let vals = sparse.values();
    let vspan = Span {
        offset: vals.offset(),
        count: sc,
        elem,
        stride: elem,
    };
    let vbytes = strided(
        file,
        acc.index(),
        data,
        &vals.view(),
        vspan,
        "sparse values",
    )?;
    for k in 0..sc {
        let i = read_component(&ibytes[k * isize..], itype, false) as usize;
        if i >= count {
            return Err(aerr(format!(
                "sparse index {i} is beyond the accessor's {count} elements"
            )));
        }
        for c in 0..n {
            out[i * n + c] = read_component(
                &vbytes[k * elem + c * csize..],
                acc.data_type(),
                acc.normalized(),
            );
        }
    }
    Ok(())
}

/// Reads an index accessor (unsigned SCALAR).
pub(crate) fn read_indices(
    file: &str,
    data: &GltfData,
    acc: &gltf::Accessor,
) -> Result<Vec<u32>, ImportError> {
    if !matches!(
        acc.data_type(),
        DataType::U8 | DataType::U16 | DataType::U32
    ) || acc.normalized()
    {
        return Err(ImportError::Accessor {
            file: file.to_string(),
            accessor: acc.index(),
            what: format!(
                "indices must be unsigned integers, found {:?}",
                acc.data_type()
            ),
        });
    }
    Ok(read_f64(file, data, acc, &[Dimensions::Scalar], "indices")?
        .into_iter()
        .map(|v| v as u32)
        .collect())
}
