//! The wire core's bounded vector without iceoryx2: [`BoundedVec`] has
//! `iceoryx2_bb_container::vector::StaticVec`'s layout (`repr(C)`: the
//! `[T; N]` elements, then the length as `u64`) and its serde form (a
//! sequence), so a build without `std` (a robot's firmware) sends and
//! reads the very same bytes. That crate cannot build for targets without
//! 64-bit atomics (`thumbv7em-none-eabihf`, most Cortex-M), which is why
//! the wire core does not use it there. With `std` the messages keep
//! iceoryx2's own type (shared memory needs its `ZeroCopySend`);
//! [`crate::vec`] names whichever one the build has.

use core::fmt;
use core::marker::PhantomData;
use core::ops::Deref;
use serde::de::{Deserialize, Deserializer, SeqAccess, Visitor};
use serde::ser::{Serialize, Serializer};

/// A vector of at most `N` elements held inline: iceoryx2's `StaticVec`
/// layout and serde form, with no atomics and no `unsafe`.
#[repr(C)]
#[derive(Clone, PartialEq, Eq)]
pub struct BoundedVec<T, const N: usize> {
    data: [T; N],
    len: u64,
}

/// A push onto a full [`BoundedVec`]: the element was not added.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Full;

impl<T: Default, const N: usize> Default for BoundedVec<T, N> {
    fn default() -> Self {
        BoundedVec {
            data: core::array::from_fn(|_| T::default()),
            len: 0,
        }
    }
}

/// What the wire core calls on a bounded vector, under the names of
/// iceoryx2's `Vector` trait, so code written against one builds with the
/// other ([`crate::vec::Vector`]).
pub trait Vector<T> {
    /// Appends `value`, or refuses it when full.
    fn push(&mut self, value: T) -> Result<(), Full>;
    /// Elements held.
    fn len(&self) -> usize;
    /// Most elements it can hold.
    fn capacity(&self) -> usize;
    /// Drops every element.
    fn clear(&mut self);
    /// The elements held, in order.
    fn as_slice(&self) -> &[T];
    /// Whether it holds nothing.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Whether a push would be refused.
    fn is_full(&self) -> bool {
        self.len() >= self.capacity()
    }
}

impl<T, const N: usize> Vector<T> for BoundedVec<T, N> {
    fn push(&mut self, value: T) -> Result<(), Full> {
        let i = self.len();
        let slot = self.data.get_mut(i).ok_or(Full)?;
        *slot = value;
        self.len += 1;
        Ok(())
    }

    fn len(&self) -> usize {
        // never above N: only push and deserialize grow it, both bounded
        (self.len as usize).min(N)
    }

    fn capacity(&self) -> usize {
        N
    }

    fn clear(&mut self) {
        self.len = 0;
    }

    fn as_slice(&self) -> &[T] {
        &self.data[..self.len()]
    }
}

impl<T, const N: usize> Deref for BoundedVec<T, N> {
    type Target = [T];

    fn deref(&self) -> &[T] {
        self.as_slice()
    }
}

impl<T: fmt::Debug, const N: usize> fmt::Debug for BoundedVec<T, N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

impl<T: Serialize, const N: usize> Serialize for BoundedVec<T, N> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.as_slice().serialize(serializer)
    }
}

struct BoundedVisitor<T, const N: usize>(PhantomData<T>);

impl<'de, T: Deserialize<'de> + Default, const N: usize> Visitor<'de> for BoundedVisitor<T, N> {
    type Value = BoundedVec<T, N>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "an array of at most {N} elements")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut v = BoundedVec::default();
        while let Some(e) = seq.next_element()? {
            if v.push(e).is_err() {
                return Err(serde::de::Error::custom(format_args!(
                    "the array can hold at most {N} elements"
                )));
            }
        }
        Ok(v)
    }
}

impl<'de, T: Deserialize<'de> + Default, const N: usize> Deserialize<'de> for BoundedVec<T, N> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_seq(BoundedVisitor::<T, N>(PhantomData))
    }
}

#[cfg(all(test, feature = "std"))]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::{BoundedVec, Vector as _};
    use crate::{
        DoorInfo, FurnitureInfo, GoalInfo, MAX_DOORS, MAX_FURNITURE, MAX_GOALS, MAX_ROOMS,
        MAX_SEEN, RoomInfo, SeenObject,
    };
    use core::mem::{align_of, size_of};
    use iceoryx2_bb_container::vector::{StaticVec, Vector as _};

    /// Same size, alignment, postcard bytes and JSON as iceoryx2's type for
    /// `items`, and each decodes the other's bytes to the same elements.
    fn same_as_static_vec<T, const N: usize>(items: &[T])
    where
        T: Clone + Default + PartialEq + core::fmt::Debug + serde::Serialize,
        T: for<'de> serde::Deserialize<'de>,
    {
        assert_eq!(size_of::<BoundedVec<T, N>>(), size_of::<StaticVec<T, N>>());
        assert_eq!(
            align_of::<BoundedVec<T, N>>(),
            align_of::<StaticVec<T, N>>()
        );
        let mut ours = BoundedVec::<T, N>::default();
        let mut theirs = StaticVec::<T, N>::new();
        for i in items {
            ours.push(i.clone()).unwrap();
            theirs.push(i.clone()).unwrap();
        }
        let a = postcard::to_allocvec(&ours).unwrap();
        let b = postcard::to_allocvec(&theirs).unwrap();
        assert_eq!(a, b);
        let back: StaticVec<T, N> = postcard::from_bytes(&a).unwrap();
        assert_eq!(back.as_slice(), items);
        let back: BoundedVec<T, N> = postcard::from_bytes(&b).unwrap();
        assert_eq!(back.as_slice(), items);
        assert_eq!(
            serde_json::to_string(&ours).unwrap(),
            serde_json::to_string(&theirs).unwrap()
        );
    }

    #[test]
    fn every_message_vector_matches_iceoryx2s_static_vec() {
        let seen = SeenObject {
            id: 7,
            x: 1.5,
            ..SeenObject::default()
        };
        same_as_static_vec::<SeenObject, MAX_SEEN>(&[seen; MAX_SEEN]);
        same_as_static_vec::<SeenObject, MAX_SEEN>(&[]);
        let room = RoomInfo {
            max_x: 5.0,
            ..RoomInfo::default()
        };
        same_as_static_vec::<RoomInfo, MAX_ROOMS>(&[room, RoomInfo::default()]);
        same_as_static_vec::<DoorInfo, MAX_DOORS>(&[DoorInfo::default()]);
        same_as_static_vec::<FurnitureInfo, MAX_FURNITURE>(&[FurnitureInfo::default(); 3]);
        same_as_static_vec::<GoalInfo, MAX_GOALS>(&[GoalInfo::default()]);
    }

    #[test]
    fn a_full_vector_refuses_and_an_oversized_sequence_does_not_decode() {
        let mut v = BoundedVec::<u16, 2>::default();
        assert!(v.push(1).is_ok() && v.push(2).is_ok());
        assert!(v.push(3).is_err());
        assert_eq!((v.len(), v.is_full(), &v[..]), (2, true, &[1u16, 2][..]));
        let three = postcard::to_allocvec(&[1u16, 2, 3][..]).unwrap();
        assert!(postcard::from_bytes::<BoundedVec<u16, 2>>(&three).is_err());
        v.clear();
        assert!(v.is_empty());
    }
}
