//! Minimal NumPy `.npy` I/O for 2-D little-endian f64/f32 arrays (writes C order; reads C
//! or Fortran order).

use std::io::{self, Read, Write};

/// A 2-D array read from a `.npy` file, converted to f64.
#[derive(Debug, Clone, PartialEq)]
pub struct Array2 {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
}

/// Writes `data` (`rows × cols`, row-major) as a float64 `.npy`.
pub fn write_f64<W: Write>(mut w: W, rows: usize, cols: usize, data: &[f64]) -> io::Result<()> {
    if data.len() != rows * cols {
        return Err(io::Error::new(io::ErrorKind::InvalidInput, "data length != rows * cols"));
    }
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    // Magic (6) + version (2) + length (2) + header + '\n' must be a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    w.write_all(b"\x93NUMPY\x01\x00")?;
    w.write_all(&(header.len() as u16).to_le_bytes())?;
    w.write_all(header.as_bytes())?;
    let mut buf = Vec::with_capacity(data.len() * 8);
    for v in data {
        buf.extend_from_slice(&v.to_le_bytes());
    }
    w.write_all(&buf)
}

fn bad(msg: impl Into<String>) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, msg.into())
}

/// Reads a 2-D `<f8` or `<f4` C-order `.npy`.
pub fn read<R: Read>(mut r: R) -> io::Result<Array2> {
    let mut magic = [0u8; 10];
    r.read_exact(&mut magic).map_err(|_| bad("not a .npy file (too short)"))?;
    if &magic[..6] != b"\x93NUMPY" {
        return Err(bad("not a .npy file (bad magic)"));
    }
    let hlen = match magic[6] {
        1 => u16::from_le_bytes([magic[8], magic[9]]) as usize,
        2 | 3 => {
            let mut more = [0u8; 2];
            r.read_exact(&mut more)?;
            u32::from_le_bytes([magic[8], magic[9], more[0], more[1]]) as usize
        }
        v => return Err(bad(format!("unsupported .npy version {v}"))),
    };
    let mut header = vec![0u8; hlen];
    r.read_exact(&mut header).map_err(|_| bad("truncated .npy header"))?;
    let header = String::from_utf8_lossy(&header);
    let descr = if header.contains("'<f8'") {
        8
    } else if header.contains("'<f4'") {
        4
    } else {
        return Err(bad(format!("unsupported dtype in {header:?} (need <f8 or <f4)")));
    };
    let fortran = header.contains("'fortran_order': True");
    let shape = header
        .split("'shape':")
        .nth(1)
        .and_then(|s| s.split('(').nth(1))
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| bad("no shape in .npy header"))?;
    let dims: Vec<usize> = shape
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| bad("bad shape")))
        .collect::<io::Result<_>>()?;
    let (rows, cols) = match dims.as_slice() {
        [r, c] => (*r, *c),
        _ => return Err(bad(format!("expected a 2-D array, shape is {dims:?}"))),
    };
    let mut raw = Vec::new();
    r.read_to_end(&mut raw)?;
    if raw.len() != rows * cols * descr {
        return Err(bad(format!("data is {} bytes, shape {rows}x{cols} needs {}", raw.len(), rows * cols * descr)));
    }
    let data: Vec<f64> = if descr == 8 {
        raw.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))).collect()
    } else {
        raw.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes")) as f64).collect()
    };
    let data = if fortran {
        // Column-major on disk: transpose into row-major.
        let mut t = vec![0.0; data.len()];
        for c in 0..cols {
            for r in 0..rows {
                t[r * cols + c] = data[c * rows + r];
            }
        }
        t
    } else {
        data
    };
    Ok(Array2 { rows, cols, data })
}

#[cfg(test)]
mod tests {
    #[test]
    fn round_trip_and_truncation() {
        let data: Vec<f64> = (0..12).map(|i| i as f64 * 0.5).collect();
        let mut buf = Vec::new();
        super::write_f64(&mut buf, 3, 4, &data).unwrap();
        assert_eq!(buf.len() % 64, 96 % 64); // header padded to 64, then 96 data bytes
        let a = super::read(&buf[..]).unwrap();
        assert_eq!((a.rows, a.cols, a.data), (3, 4, data));
        for cut in [0, 5, 20, buf.len() - 1] {
            assert!(super::read(&buf[..cut]).is_err(), "cut {cut}");
        }
    }
}
