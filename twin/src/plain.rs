//! Arrays of plain values (numbers, flags, cell states) serialized as their little-endian bytes,
//! a few large chunks rather than one item at a time: a run's state is mostly such arrays over
//! the grid, and postcard's item-by-item writes made a checkpoint cost 7-9 % of each robot's
//! thread. Used with `#[serde(with = "crate::plain")]` on a `Vec<T>`, a `Box<[T]>` or (to
//! serialize only) a `&[T]`. The bytes are the same on every machine (`to_le_bytes`); reading
//! checks every chunk's length and every value (a flag is 0 or 1, a cell state 0 to 2).

use serde::de::{DeserializeSeed, SeqAccess, Visitor};
use serde::ser::SerializeSeq;
use serde::{Deserializer, Serializer};

/// Items per chunk (at most 256 kB of bytes each).
const CHUNK: usize = 1 << 15;

/// A value of fixed size, written as its little-endian bytes.
pub(crate) trait Plain: Copy {
    const BYTES: usize;
    fn put(self, out: &mut [u8]);
    /// The value of `BYTES` bytes, or `None` when they are not one.
    fn get(b: &[u8]) -> Option<Self>;
}

macro_rules! plain_number {
    ($($t:ty),*) => {$(
        impl Plain for $t {
            const BYTES: usize = std::mem::size_of::<$t>();
            fn put(self, out: &mut [u8]) {
                out.copy_from_slice(&self.to_le_bytes());
            }
            fn get(b: &[u8]) -> Option<Self> {
                Some(<$t>::from_le_bytes(b.try_into().ok()?))
            }
        }
    )*};
}
plain_number!(u8, u16, u32, u64, f32, f64);

impl Plain for bool {
    const BYTES: usize = 1;
    fn put(self, out: &mut [u8]) {
        out[0] = u8::from(self);
    }
    fn get(b: &[u8]) -> Option<Self> {
        match b {
            [0] => Some(false),
            [1] => Some(true),
            _ => None,
        }
    }
}

impl Plain for [u32; 2] {
    const BYTES: usize = 8;
    fn put(self, out: &mut [u8]) {
        out[..4].copy_from_slice(&self[0].to_le_bytes());
        out[4..].copy_from_slice(&self[1].to_le_bytes());
    }
    fn get(b: &[u8]) -> Option<Self> {
        Some([u32::get(&b[..4])?, u32::get(&b[4..])?])
    }
}

/// What holds the items: serialized from its slice.
pub(crate) trait Items {
    type Item: Plain;
    fn items(&self) -> &[Self::Item];
}

impl<T: Plain> Items for Vec<T> {
    type Item = T;
    fn items(&self) -> &[T] {
        self
    }
}

impl<T: Plain> Items for Box<[T]> {
    type Item = T;
    fn items(&self) -> &[T] {
        self
    }
}

impl<T: Plain> Items for &[T] {
    type Item = T;
    fn items(&self) -> &[T] {
        self
    }
}

/// What holds the items: read back from a vector.
pub(crate) trait FromItems: Sized {
    type Item: Plain;
    fn from_items(v: Vec<Self::Item>) -> Self;
}

impl<T: Plain> FromItems for Vec<T> {
    type Item = T;
    fn from_items(v: Vec<T>) -> Self {
        v
    }
}

impl<T: Plain> FromItems for Box<[T]> {
    type Item = T;
    fn from_items(v: Vec<T>) -> Self {
        v.into_boxed_slice()
    }
}

/// Items serialized as [`serialize`] does, where a field attribute cannot say it (a tuple's
/// member).
pub(crate) struct Of<A>(pub A);

impl<A: Items> serde::Serialize for Of<A> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        serialize(&self.0, s)
    }
}

impl<'de, A: FromItems> serde::Deserialize<'de> for Of<A> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        deserialize(d).map(Of)
    }
}

/// One chunk of items, as bytes.
struct Chunk<'a, T>(&'a [T]);

impl<T: Plain> serde::Serialize for Chunk<'_, T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut bytes = vec![0u8; self.0.len() * T::BYTES];
        for (out, &x) in bytes.chunks_exact_mut(T::BYTES).zip(self.0) {
            x.put(out);
        }
        s.serialize_bytes(&bytes)
    }
}

/// The items of `v`: the number of chunks, then each chunk's bytes.
pub(crate) fn serialize<A: Items, S: Serializer>(v: &A, s: S) -> Result<S::Ok, S::Error> {
    let items = v.items();
    let mut seq = s.serialize_seq(Some(items.len().div_ceil(CHUNK)))?;
    for chunk in items.chunks(CHUNK) {
        seq.serialize_element(&Chunk(chunk))?;
    }
    seq.end()
}

/// [`serialize`]'s items read back.
pub(crate) fn deserialize<'de, A: FromItems, D: Deserializer<'de>>(d: D) -> Result<A, D::Error> {
    Ok(A::from_items(d.deserialize_seq(Chunks(Vec::new()))?))
}

/// The chunks' items, gathered.
struct Chunks<T>(Vec<T>);

impl<'de, T: Plain> Visitor<'de> for Chunks<T> {
    type Value = Vec<T>;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "chunks of {}-byte values", T::BYTES)
    }

    fn visit_seq<S: SeqAccess<'de>>(mut self, mut seq: S) -> Result<Vec<T>, S::Error> {
        while seq.next_element_seed(Append(&mut self.0))?.is_some() {}
        Ok(self.0)
    }
}

/// One chunk's items appended to a vector.
struct Append<'v, T>(&'v mut Vec<T>);

impl<'de, T: Plain> DeserializeSeed<'de> for Append<'_, T> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_bytes(self)
    }
}

impl<'de, T: Plain> Visitor<'de> for Append<'_, T> {
    type Value = ();

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "the bytes of {}-byte values", T::BYTES)
    }

    fn visit_bytes<E: serde::de::Error>(self, b: &[u8]) -> Result<(), E> {
        if !b.len().is_multiple_of(T::BYTES) {
            return Err(E::custom(format!("a chunk of {} bytes, not whole {}-byte values", b.len(), T::BYTES)));
        }
        self.0.reserve(b.len() / T::BYTES);
        for (i, v) in b.chunks_exact(T::BYTES).enumerate() {
            let x = T::get(v).ok_or_else(|| E::custom(format!("value {i} of a chunk is not one ({v:?})")))?;
            self.0.push(x);
        }
        Ok(())
    }

    fn visit_byte_buf<E: serde::de::Error>(self, b: Vec<u8>) -> Result<(), E> {
        self.visit_bytes(&b)
    }

    fn visit_seq<S: SeqAccess<'de>>(self, mut seq: S) -> Result<(), S::Error> {
        // Formats that give bytes as a sequence of numbers.
        let mut b = Vec::new();
        while let Some(x) = seq.next_element::<u8>()? {
            b.push(x);
        }
        self.visit_bytes::<S::Error>(&b)
    }
}

#[cfg(test)]
mod tests {
    use super::Plain;
    use serde::{Deserialize, Serialize};

    #[derive(Serialize, Deserialize, PartialEq, Debug)]
    struct Arrays {
        #[serde(with = "super")]
        a: Vec<f32>,
        #[serde(with = "super")]
        b: Box<[u16]>,
        #[serde(with = "super")]
        c: Vec<bool>,
        #[serde(with = "super")]
        d: Vec<[u32; 2]>,
        after: u32,
    }

    fn arrays(n: usize) -> Arrays {
        Arrays {
            a: (0..n).map(|i| (i as f32).sqrt() * if i % 3 == 0 { -1.0 } else { 1.0 }).collect(),
            b: (0..n).map(|i| (i * 7919) as u16).collect(),
            c: (0..n).map(|i| i % 5 == 1).collect(),
            d: (0..n).map(|i| [i as u32, u32::MAX - i as u32]).collect(),
            after: 0xdead_beef,
        }
    }

    #[test]
    fn arrays_read_back_exactly_whatever_their_length() {
        // Empty, one short chunk, a whole chunk, and chunks with a short last one.
        for n in [0, 1, 17, super::CHUNK, 2 * super::CHUNK + 5] {
            let v = arrays(n);
            let bytes = postcard::to_stdvec(&v).unwrap();
            let back: Arrays = postcard::from_bytes(&bytes).unwrap();
            assert_eq!(back, v);
            // NaN's bits too.
            let nan = Arrays { a: vec![f32::from_bits(0x7fc0_1234)], ..arrays(1) };
            let back: Arrays = postcard::from_bytes(&postcard::to_stdvec(&nan).unwrap()).unwrap();
            assert_eq!(back.a[0].to_bits(), 0x7fc0_1234);
        }
    }

    #[test]
    fn the_bytes_are_little_endian_in_chunks() {
        #[derive(Serialize)]
        struct One(#[serde(with = "super")] Vec<u32>);
        // One chunk (varint 1), of 8 bytes (varint 8), then each value's bytes.
        assert_eq!(postcard::to_stdvec(&One(vec![1, 0x0102_0304])).unwrap(), [1, 8, 1, 0, 0, 0, 4, 3, 2, 1]);
        assert_eq!(postcard::to_stdvec(&One(vec![])).unwrap(), [0]);
    }

    #[test]
    fn bad_bytes_are_refused_not_read() {
        #[derive(Deserialize, Debug)]
        struct Flags(#[serde(with = "super")] Vec<bool>);
        #[derive(Deserialize, Debug)]
        struct Words(#[serde(with = "super")] Vec<u32>);
        // A flag of 2.
        let e = postcard::from_bytes::<Flags>(&[1, 3, 0, 1, 2]).unwrap_err();
        assert!(matches!(e, postcard::Error::SerdeDeCustom), "{e:?}");
        // A chunk of 5 bytes for 4-byte values.
        assert!(postcard::from_bytes::<Words>(&[1, 5, 1, 2, 3, 4, 5]).is_err());
        // A chunk cut short, and a missing chunk.
        assert!(postcard::from_bytes::<Words>(&[1, 8, 1, 2, 3, 4]).is_err());
        assert!(postcard::from_bytes::<Words>(&[2, 4, 1, 2, 3, 4]).is_err());
        assert_eq!(bool::get(&[1]), Some(true));
        // The same bytes, whole.
        assert_eq!(postcard::from_bytes::<Flags>(&[1, 3, 0, 1, 1]).unwrap().0, [false, true, true]);
        assert_eq!(postcard::from_bytes::<Words>(&[1, 4, 1, 2, 3, 4]).unwrap().0, [0x0403_0201]);
    }
}
