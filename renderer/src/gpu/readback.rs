//! GPU → CPU copies. Texture rows in a buffer copy are padded to 256 bytes
//! (`COPY_BYTES_PER_ROW_ALIGNMENT`); [`TextureReadback`] pads on the GPU side and
//! strips the padding on the CPU side.

use crate::error::{RenderError, Result};

pub(crate) fn padded_row_bytes(width: u32, bytes_per_pixel: u32) -> u32 {
    let unpadded = width * bytes_per_pixel;
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    unpadded.div_ceil(align) * align
}

/// A buffer of `size` bytes, not mapped: what every pass allocates and then fills or
/// reads on the GPU.
pub(crate) fn empty_buffer(device: &wgpu::Device, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: false,
    })
}

/// A buffer holding `bytes`, sized at least 16 bytes and in whole words (what uniforms
/// and queue writes need).
pub(crate) fn filled_buffer(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    label: &str,
    bytes: &[u8],
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    let size = (bytes.len() as u64).max(16).next_multiple_of(4);
    let buffer = empty_buffer(device, label, size, usage | wgpu::BufferUsages::COPY_DST);
    queue.write_buffer(&buffer, 0, bytes);
    buffer
}
/// A mappable buffer that receives one texture per copy.
pub(crate) struct TextureReadback {
    pub buffer: wgpu::Buffer,
    width: u32,
    height: u32,
    bytes_per_pixel: u32,
    aspect: wgpu::TextureAspect,
}

impl TextureReadback {
    pub fn new(
        device: &wgpu::Device,
        label: &str,
        width: u32,
        height: u32,
        bytes_per_pixel: u32,
        aspect: wgpu::TextureAspect,
    ) -> Self {
        let size = padded_row_bytes(width, bytes_per_pixel) as u64 * height as u64;
        TextureReadback {
            buffer: empty_buffer(
                device,
                label,
                size,
                wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            ),
            width,
            height,
            bytes_per_pixel,
            aspect,
        }
    }

    pub fn copy_from(&self, encoder: &mut wgpu::CommandEncoder, texture: &wgpu::Texture) {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: self.aspect,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded_row_bytes(self.width, self.bytes_per_pixel)),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
    }

    /// Reads the mapped buffer into tightly packed rows. The buffer must be mapped.
    pub fn read(&self) -> Result<Vec<u8>> {
        let row = (self.width * self.bytes_per_pixel) as usize;
        let padded = padded_row_bytes(self.width, self.bytes_per_pixel) as usize;
        let view = self
            .buffer
            .slice(..)
            .get_mapped_range()
            .map_err(|e| RenderError::Gpu(format!("reading back a texture: {e:?}")))?;
        let out = if row == padded {
            // Rows are already aligned (widths that are multiples of 64 or 16 texels).
            view[..row * self.height as usize].to_vec()
        } else {
            let mut out = Vec::with_capacity(row * self.height as usize);
            for r in 0..self.height as usize {
                out.extend_from_slice(&view[r * padded..r * padded + row]);
            }
            out
        };
        drop(view);
        self.buffer.unmap();
        Ok(out)
    }
}

/// Maps every buffer for reading and waits until all are mapped.
pub(crate) fn map_all(device: &wgpu::Device, buffers: &[&wgpu::Buffer]) -> Result<()> {
    let (tx, rx) = std::sync::mpsc::channel();
    for (i, b) in buffers.iter().enumerate() {
        let tx = tx.clone();
        b.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send((i, r));
        });
    }
    drop(tx);
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| RenderError::Gpu(format!("waiting for the GPU: {e}")))?;
    for _ in 0..buffers.len() {
        match rx.recv() {
            Ok((_, Ok(()))) => {}
            Ok((i, Err(e))) => return Err(RenderError::Gpu(format!("mapping readback buffer {i}: {e}"))),
            Err(_) => return Err(RenderError::Gpu("a readback buffer was never mapped".into())),
        }
    }
    Ok(())
}

/// Reads a mapped plain buffer (no row padding) and unmaps it.
pub(crate) fn read_buffer(buffer: &wgpu::Buffer) -> Result<Vec<u8>> {
    let view = buffer
        .slice(..)
        .get_mapped_range()
        .map_err(|e| RenderError::Gpu(format!("reading back a buffer: {e:?}")))?;
    let out = view.to_vec();
    drop(view);
    buffer.unmap();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_padded_to_256_bytes() {
        assert_eq!(padded_row_bytes(64, 4), 256);
        assert_eq!(padded_row_bytes(65, 4), 512);
        assert_eq!(padded_row_bytes(1, 16), 256);
        assert_eq!(padded_row_bytes(100, 16), 1792);
    }
}
