//! Layout descriptions of the messages: what `docs/icd.md` lists and what a
//! component in another language mirrors.

/// Element type of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    F64,
    U64,
    U32,
    U8,
}

impl Kind {
    /// Size in bytes.
    pub fn size(self) -> usize {
        match self {
            Kind::F64 | Kind::U64 => 8,
            Kind::U32 => 4,
            Kind::U8 => 1,
        }
    }

    /// Rust spelling.
    pub fn rust(self) -> &'static str {
        match self {
            Kind::F64 => "f64",
            Kind::U64 => "u64",
            Kind::U32 => "u32",
            Kind::U8 => "u8",
        }
    }

    /// Read one element at `off` from native-endian bytes, as f64 (u64
    /// values above 2^53 lose precision; the CSV export prints u64 fields
    /// with [`Kind::read_u64`] instead).
    pub fn read_f64(self, bytes: &[u8], off: usize) -> f64 {
        match self {
            Kind::F64 => f64::from_ne_bytes(bytes[off..off + 8].try_into().expect("8 bytes")),
            _ => self.read_u64(bytes, off) as f64,
        }
    }

    /// Read one integer element at `off`.
    pub fn read_u64(self, bytes: &[u8], off: usize) -> u64 {
        match self {
            Kind::F64 => {
                f64::from_ne_bytes(bytes[off..off + 8].try_into().expect("8 bytes")) as u64
            }
            Kind::U64 => u64::from_ne_bytes(bytes[off..off + 8].try_into().expect("8 bytes")),
            Kind::U32 => {
                u32::from_ne_bytes(bytes[off..off + 4].try_into().expect("4 bytes")) as u64
            }
            Kind::U8 => bytes[off] as u64,
        }
    }
}

/// A plain field type: a scalar or a fixed array of scalars.
pub trait Scalar {
    const KIND: Kind;
    const COUNT: usize;
    const ZERO: Self;
}

macro_rules! scalar {
    ($t:ty, $k:ident, $z:expr) => {
        impl Scalar for $t {
            const KIND: Kind = Kind::$k;
            const COUNT: usize = 1;
            const ZERO: Self = $z;
        }
    };
}
scalar!(f64, F64, 0.0);
scalar!(u64, U64, 0);
scalar!(u32, U32, 0);
scalar!(u8, U8, 0);

impl<T: Scalar + Copy, const N: usize> Scalar for [T; N] {
    const KIND: Kind = T::KIND;
    const COUNT: usize = N;
    const ZERO: Self = [T::ZERO; N];
}

/// One field of a message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// Name (header fields as `header.seq`).
    pub name: &'static str,
    /// Byte offset from the start of the message.
    pub offset: usize,
    /// Element type.
    pub kind: Kind,
    /// Number of elements (1 for a scalar).
    pub count: usize,
    /// Unit.
    pub unit: &'static str,
    /// Meaning, frame.
    pub doc: &'static str,
}

impl Field {
    /// Size in bytes.
    pub fn size(&self) -> usize {
        self.kind.size() * self.count
    }

    /// Rust spelling of the type.
    pub fn rust_type(&self) -> String {
        if self.count == 1 {
            self.kind.rust().to_string()
        } else {
            format!("[{}; {}]", self.kind.rust(), self.count)
        }
    }
}

/// A message whose layout is described field by field.
///
/// # Safety
///
/// An implementer is `#[repr(C)]`, made only of plain numbers (integers,
/// floats, arrays of them) with every padding byte an explicit field: then
/// all its bytes are initialised ([`Layout::as_bytes`]) and any bit pattern
/// of the right length is a valid value ([`Layout::from_bytes`]).
pub unsafe trait Layout: Sized {
    /// The versioned iceoryx2 type name.
    const TYPE_NAME: &'static str;
    /// Every field, in order, header first.
    fn fields() -> Vec<Field>;
    /// Size in bytes.
    fn size() -> usize {
        core::mem::size_of::<Self>()
    }
    /// Alignment in bytes.
    fn align() -> usize {
        core::mem::align_of::<Self>()
    }
    /// The raw bytes of a message (native endian).
    fn as_bytes(&self) -> &[u8] {
        // SAFETY: the trait's contract: #[repr(C)] plain numbers with
        // explicit padding fields, so all size_of::<Self>() bytes are
        // initialised.
        unsafe {
            core::slice::from_raw_parts(
                (self as *const Self).cast::<u8>(),
                core::mem::size_of::<Self>(),
            )
        }
    }
    /// A message from its raw bytes (native endian), if there are exactly
    /// `size_of::<Self>()` of them: what [`Layout::as_bytes`] gave on a
    /// host of the same endianness (the Zenoh bridge).
    fn from_bytes(bytes: &[u8]) -> Option<Self> {
        (bytes.len() == core::mem::size_of::<Self>()).then(|| {
            // SAFETY: the length is checked, and by the trait's contract any
            // bit pattern is a valid value; the read is unaligned because
            // `bytes` has no alignment guarantee.
            unsafe { core::ptr::read_unaligned(bytes.as_ptr().cast::<Self>()) }
        })
    }
}
