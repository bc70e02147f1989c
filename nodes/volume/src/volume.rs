//! A 3D image: voxels plus the geometry that places them in world space (millimetres, as
//! MetaImage, NRRD and NIfTI store it). Index (i, j, k) with i fastest in memory.

/// Voxel values, in the element type the file stored.
#[derive(Debug, Clone, PartialEq)]
pub enum Voxels {
    U8(Vec<u8>),
    I8(Vec<i8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    U32(Vec<u32>),
    I32(Vec<i32>),
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// The element types, with their names in each format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElementType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
    F64,
}

impl ElementType {
    pub fn size(self) -> usize {
        match self {
            ElementType::U8 | ElementType::I8 => 1,
            ElementType::U16 | ElementType::I16 => 2,
            ElementType::U32 | ElementType::I32 | ElementType::F32 => 4,
            ElementType::F64 => 8,
        }
    }

    /// Decodes `n` little- or big-endian elements from `bytes` (which holds exactly n·size).
    pub fn decode(self, bytes: &[u8], big_endian: bool) -> Voxels {
        macro_rules! conv {
            ($t:ty, $v:ident) => {{
                const S: usize = std::mem::size_of::<$t>();
                Voxels::$v(
                    bytes
                        .chunks_exact(S)
                        .map(|c| {
                            let a: [u8; S] = c.try_into().expect("chunk size");
                            if big_endian { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }
                        })
                        .collect(),
                )
            }};
        }
        match self {
            ElementType::U8 => Voxels::U8(bytes.to_vec()),
            ElementType::I8 => Voxels::I8(bytes.iter().map(|&b| b as i8).collect()),
            ElementType::U16 => conv!(u16, U16),
            ElementType::I16 => conv!(i16, I16),
            ElementType::U32 => conv!(u32, U32),
            ElementType::I32 => conv!(i32, I32),
            ElementType::F32 => conv!(f32, F32),
            ElementType::F64 => conv!(f64, F64),
        }
    }
}

impl Voxels {
    pub fn len(&self) -> usize {
        match self {
            Voxels::U8(v) => v.len(),
            Voxels::I8(v) => v.len(),
            Voxels::U16(v) => v.len(),
            Voxels::I16(v) => v.len(),
            Voxels::U32(v) => v.len(),
            Voxels::I32(v) => v.len(),
            Voxels::F32(v) => v.len(),
            Voxels::F64(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn element_type(&self) -> ElementType {
        match self {
            Voxels::U8(_) => ElementType::U8,
            Voxels::I8(_) => ElementType::I8,
            Voxels::U16(_) => ElementType::U16,
            Voxels::I16(_) => ElementType::I16,
            Voxels::U32(_) => ElementType::U32,
            Voxels::I32(_) => ElementType::I32,
            Voxels::F32(_) => ElementType::F32,
            Voxels::F64(_) => ElementType::F64,
        }
    }

    /// Little-endian bytes.
    pub fn to_le_bytes(&self) -> Vec<u8> {
        macro_rules! le {
            ($v:expr) => {
                $v.iter().flat_map(|x| x.to_le_bytes()).collect()
            };
        }
        match self {
            Voxels::U8(v) => v.clone(),
            Voxels::I8(v) => v.iter().map(|&x| x as u8).collect(),
            Voxels::U16(v) => le!(v),
            Voxels::I16(v) => le!(v),
            Voxels::U32(v) => le!(v),
            Voxels::I32(v) => le!(v),
            Voxels::F32(v) => le!(v),
            Voxels::F64(v) => le!(v),
        }
    }

    pub fn get_f64(&self, i: usize) -> f64 {
        match self {
            Voxels::U8(v) => v[i] as f64,
            Voxels::I8(v) => v[i] as f64,
            Voxels::U16(v) => v[i] as f64,
            Voxels::I16(v) => v[i] as f64,
            Voxels::U32(v) => v[i] as f64,
            Voxels::I32(v) => v[i] as f64,
            Voxels::F32(v) => v[i] as f64,
            Voxels::F64(v) => v[i],
        }
    }
}

/// Voxels plus geometry. `axes[a]` is the world direction (unit vector) of index axis `a`;
/// world = origin + Σ_a index[a]·spacing[a]·axes[a], in millimetres.
#[derive(Debug, Clone, PartialEq)]
pub struct Volume {
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    pub origin: [f64; 3],
    pub axes: [[f64; 3]; 3],
    pub voxels: Voxels,
}

/// A volume whose fields disagree with each other.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VolumeError {
    #[error("dims {dims:?} need {expected} voxels but {got} were given")]
    Size { dims: [usize; 3], expected: usize, got: usize },
    #[error("spacing {0:?} must be finite and positive")]
    Spacing([f64; 3]),
    #[error("origin or direction has a non-finite value")]
    Geometry,
}

pub const IDENTITY_AXES: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

impl Volume {
    pub fn new(dims: [usize; 3], spacing: [f64; 3], origin: [f64; 3], voxels: Voxels) -> Result<Volume, VolumeError> {
        let v = Volume { dims, spacing, origin, axes: IDENTITY_AXES, voxels };
        v.validate()?;
        Ok(v)
    }

    pub fn validate(&self) -> Result<(), VolumeError> {
        let expected = self.dims.iter().product::<usize>();
        if expected != self.voxels.len() {
            return Err(VolumeError::Size { dims: self.dims, expected, got: self.voxels.len() });
        }
        if self.spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(VolumeError::Spacing(self.spacing));
        }
        if self.origin.iter().chain(self.axes.iter().flatten()).any(|v| !v.is_finite()) {
            return Err(VolumeError::Geometry);
        }
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.voxels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    /// Linear index of voxel (i, j, k).
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// World position (mm) of a continuous index.
    pub fn world_from_index(&self, idx: [f64; 3]) -> [f64; 3] {
        let mut p = self.origin;
        for a in 0..3 {
            for (d, pd) in p.iter_mut().enumerate() {
                *pd += idx[a] * self.spacing[a] * self.axes[a][d];
            }
        }
        p
    }

    /// Continuous index of a world position (mm); exact for orthonormal axes.
    pub fn index_from_world(&self, p: [f64; 3]) -> [f64; 3] {
        let d = [p[0] - self.origin[0], p[1] - self.origin[1], p[2] - self.origin[2]];
        let mut idx = [0.0; 3];
        for a in 0..3 {
            idx[a] = (0..3).map(|c| d[c] * self.axes[a][c]).sum::<f64>() / self.spacing[a];
        }
        idx
    }

    /// The voxels as 8-bit intensities: u8 as is, other types scaled min → 0, max → 255.
    pub fn to_u8(&self) -> Vec<u8> {
        if let Voxels::U8(v) = &self.voxels {
            return v.clone();
        }
        let n = self.len();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..n {
            let v = self.voxels.get_f64(i);
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        let range = if hi > lo { hi - lo } else { 1.0 };
        (0..n)
            .map(|i| {
                let v = self.voxels.get_f64(i);
                if v.is_finite() { ((v - lo) / range * 255.0).round().clamp(0.0, 255.0) as u8 } else { 0 }
            })
            .collect()
    }
}
