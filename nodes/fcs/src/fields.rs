//! Reading named numeric fields out of any message, fast: a serde serializer that walks
//! the message and picks the wanted leaves by path (`p_rad_s`, `velocity_body_m_s[2]`,
//! `a.b`), with no allocation and no JSON. The same paths as
//! [`msgs::Payload::numeric_fields`] gives.

use serde::ser::{self, Serialize};
use std::fmt;

/// One step of a field path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Seg {
    Field(String),
    Index(usize),
}

/// Parses `a.b[3]` into segments; `None` if malformed.
pub fn parse_path(p: &str) -> Option<Vec<Seg>> {
    let mut out = Vec::new();
    for part in p.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if name.is_empty() {
            return None;
        }
        out.push(Seg::Field(name.to_owned()));
        while !rest.is_empty() {
            let close = rest.find(']')?;
            out.push(Seg::Index(rest.get(1..close)?.parse().ok()?));
            rest = &rest[close + 1..];
            if !rest.is_empty() && !rest.starts_with('[') {
                return None;
            }
        }
    }
    Some(out)
}

/// Writes the value of each wanted path into `out[slot]`; returns, per wanted path,
/// whether it was found.
///
/// The walk descends only into the fields and elements that some wanted path goes
/// through, and stops as soon as every wanted path has been found: a message is read
/// in about as many steps as it has wanted leaves, not as it has leaves.
pub fn extract<T: Serialize>(
    value: &T,
    wanted: &[(Vec<Seg>, usize)],
    out: &mut [f64],
    found: &mut [bool],
) {
    if wanted.is_empty() {
        return;
    }
    let mut w = Walker {
        depth: 0,
        // Each wanted path is one bit; more than 64 are read in chunks of 64.
        alive: 0,
        left: 0,
        wanted: &[],
        out,
        found: &mut [],
    };
    for (chunk, fchunk) in wanted.chunks(64).zip(found.chunks_mut(64)) {
        w.depth = 0;
        w.alive = if chunk.len() == 64 {
            u64::MAX
        } else {
            (1u64 << chunk.len()) - 1
        };
        w.left = fchunk.iter().filter(|f| !**f).count();
        if w.left == 0 {
            continue;
        }
        w.wanted = chunk;
        w.found = fchunk;
        // The walker fails only to stop early: its error type exists to satisfy serde.
        let _ = value.serialize(&mut w);
    }
}

struct Walker<'a> {
    /// Segments of the current position below the message.
    depth: usize,
    /// The wanted paths (bits, by index into `wanted`) whose first `depth` segments are
    /// the current position.
    alive: u64,
    /// Wanted paths not found yet.
    left: usize,
    wanted: &'a [(Vec<Seg>, usize)],
    out: &'a mut [f64],
    found: &'a mut [bool],
}

/// The bits of `alive` whose path continues with a segment for which `is` holds.
#[inline]
fn next_alive(
    wanted: &[(Vec<Seg>, usize)],
    alive: u64,
    depth: usize,
    is: impl Fn(&Seg) -> bool,
) -> u64 {
    let mut bits = alive;
    let mut next = 0;
    while bits != 0 {
        let i = bits.trailing_zeros() as usize;
        bits &= bits - 1;
        if wanted[i].0.get(depth).is_some_and(&is) {
            next |= 1 << i;
        }
    }
    next
}

impl Walker<'_> {
    fn leaf(&mut self, v: f64) -> Result<(), Never> {
        let mut bits = self.alive;
        while bits != 0 {
            let i = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            let (p, slot) = &self.wanted[i];
            if p.len() == self.depth {
                self.out[*slot] = v;
                if !self.found[i] {
                    self.found[i] = true;
                    self.left -= 1;
                }
            }
        }
        if self.left == 0 {
            // Everything wanted is read: stop the walk.
            return Err(Never);
        }
        Ok(())
    }

    /// Serializes `v` one segment further down, if a wanted path goes there.
    fn descend<T: ?Sized + Serialize>(&mut self, next: u64, v: &T) -> Result<(), Never> {
        if next == 0 {
            return Ok(());
        }
        let alive = self.alive;
        self.alive = next;
        self.depth += 1;
        let r = v.serialize(&mut *self);
        self.depth -= 1;
        self.alive = alive;
        r
    }

    fn field<T: ?Sized + Serialize>(&mut self, key: &str, v: &T) -> Result<(), Never> {
        let next = next_alive(
            self.wanted,
            self.alive,
            self.depth,
            |s| matches!(s, Seg::Field(x) if x == key),
        );
        self.descend(next, v)
    }

    fn element<T: ?Sized + Serialize>(&mut self, i: usize, v: &T) -> Result<(), Never> {
        let next = next_alive(
            self.wanted,
            self.alive,
            self.depth,
            |s| matches!(s, Seg::Index(x) if *x == i),
        );
        self.descend(next, v)
    }
}

#[derive(Debug)]
pub struct Never;
impl fmt::Display for Never {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("field walk")
    }
}
impl std::error::Error for Never {}
impl ser::Error for Never {
    fn custom<T: fmt::Display>(_: T) -> Self {
        Never
    }
}

struct Seq<'a, 'b> {
    w: &'a mut Walker<'b>,
    i: usize,
}

macro_rules! leaf_num {
    ($($f:ident: $t:ty),*) => {
        $(fn $f(self, v: $t) -> Result<(), Never> {
            self.leaf(v as f64)
        })*
    };
}

impl<'a, 'b> ser::Serializer for &'a mut Walker<'b> {
    type Ok = ();
    type Error = Never;
    type SerializeSeq = Seq<'a, 'b>;
    type SerializeTuple = Seq<'a, 'b>;
    type SerializeTupleStruct = Seq<'a, 'b>;
    type SerializeTupleVariant = Seq<'a, 'b>;
    type SerializeMap = ser::Impossible<(), Never>;
    type SerializeStruct = Self;
    type SerializeStructVariant = Self;

    leaf_num!(serialize_f64: f64, serialize_f32: f32, serialize_i8: i8, serialize_i16: i16,
        serialize_i32: i32, serialize_i64: i64, serialize_u8: u8, serialize_u16: u16,
        serialize_u32: u32, serialize_u64: u64);

    fn serialize_bool(self, _: bool) -> Result<(), Never> {
        Ok(())
    }
    fn serialize_char(self, _: char) -> Result<(), Never> {
        Ok(())
    }
    fn serialize_str(self, _: &str) -> Result<(), Never> {
        Ok(())
    }
    fn serialize_bytes(self, _: &[u8]) -> Result<(), Never> {
        Ok(())
    }
    fn serialize_none(self) -> Result<(), Never> {
        Ok(())
    }
    fn serialize_some<T: ?Sized + Serialize>(self, v: &T) -> Result<(), Never> {
        v.serialize(self)
    }
    fn serialize_unit(self) -> Result<(), Never> {
        Ok(())
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<(), Never> {
        Ok(())
    }
    fn serialize_unit_variant(self, _: &'static str, _: u32, _: &'static str) -> Result<(), Never> {
        Ok(())
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<(), Never> {
        v.serialize(self)
    }
    /// The payload enum: its variant is not part of the field path.
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        v: &T,
    ) -> Result<(), Never> {
        v.serialize(self)
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<Seq<'a, 'b>, Never> {
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_tuple(self, _: usize) -> Result<Seq<'a, 'b>, Never> {
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_tuple_struct(self, _: &'static str, _: usize) -> Result<Seq<'a, 'b>, Never> {
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Seq<'a, 'b>, Never> {
        Ok(Seq { w: self, i: 0 })
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Never> {
        Err(Never)
    }
    fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self, Never> {
        Ok(self)
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self, Never> {
        Ok(self)
    }
}

impl Seq<'_, '_> {
    fn element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), Never> {
        let r = self.w.element(self.i, v);
        self.i += 1;
        r
    }
}

impl ser::SerializeSeq for Seq<'_, '_> {
    type Ok = ();
    type Error = Never;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), Never> {
        self.element(v)
    }
    fn end(self) -> Result<(), Never> {
        Ok(())
    }
}
impl ser::SerializeTuple for Seq<'_, '_> {
    type Ok = ();
    type Error = Never;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), Never> {
        self.element(v)
    }
    fn end(self) -> Result<(), Never> {
        Ok(())
    }
}
impl ser::SerializeTupleStruct for Seq<'_, '_> {
    type Ok = ();
    type Error = Never;
    fn serialize_field<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), Never> {
        self.element(v)
    }
    fn end(self) -> Result<(), Never> {
        Ok(())
    }
}
impl ser::SerializeTupleVariant for Seq<'_, '_> {
    type Ok = ();
    type Error = Never;
    fn serialize_field<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), Never> {
        self.element(v)
    }
    fn end(self) -> Result<(), Never> {
        Ok(())
    }
}

impl ser::SerializeStruct for &mut Walker<'_> {
    type Ok = ();
    type Error = Never;
    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), Never> {
        self.field(key, v)
    }
    fn end(self) -> Result<(), Never> {
        Ok(())
    }
}
impl ser::SerializeStructVariant for &mut Walker<'_> {
    type Ok = ();
    type Error = Never;
    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), Never> {
        self.field(key, v)
    }
    fn end(self) -> Result<(), Never> {
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use msgs::{Gust, Payload, StripMotion};

    #[test]
    fn agrees_with_numeric_fields() {
        // Every leaf, by the path numeric_fields() (the JSON walk of msgs) gives it.
        let ps = [
            Payload::Gust(Gust {
                wind_ned_m_s: [1.0, -2.0, 3.5],
                ..Gust::default()
            }),
            Payload::StripMotion(StripMotion {
                plunge_m: vec![0.1, 0.2],
                plunge_rate_m_s: vec![0.3],
                twist_rad: vec![],
                twist_rate_rad_s: vec![7.0, 8.0, 9.0],
            }),
        ];
        for p in &ps {
            let all = p.numeric_fields();
            let wanted: Vec<_> = all
                .iter()
                .enumerate()
                .map(|(i, (n, _))| (parse_path(n).unwrap(), i))
                .collect();
            let mut out = vec![f64::NAN; all.len()];
            let mut found = vec![false; all.len()];
            extract(p, &wanted, &mut out, &mut found);
            assert!(found.iter().all(|&f| f));
            for ((_, v), o) in all.iter().zip(&out) {
                assert_eq!(v, o);
            }
        }
        assert_eq!(parse_path("a.b[2][3]").unwrap().len(), 4);
        // A path wanted twice, a missing field, an index past the end, a path below a
        // leaf and one that stops at a vector: found where it is a leaf, else not.
        let p = &ps[1];
        let wanted: Vec<_> = [
            "twist_rate_rad_s[2]",
            "plunge_m[1]",
            "twist_rate_rad_s[2]",
            "no_such_field",
            "plunge_m[5]",
            "plunge_m[0][1]",
            "plunge_rate_m_s",
        ]
        .iter()
        .enumerate()
        .map(|(i, n)| (parse_path(n).unwrap(), i))
        .collect();
        let mut out = vec![f64::NAN; wanted.len()];
        let mut found = vec![false; wanted.len()];
        extract(p, &wanted, &mut out, &mut found);
        assert_eq!(found, [true, true, true, false, false, false, false]);
        assert_eq!(out[..3], [9.0, 0.2, 9.0]);
        assert!(out[3..].iter().all(|v| v.is_nan()));
        // More than 64 wanted paths (read 64 at a time).
        let many: Vec<_> = (0..70)
            .map(|i| {
                (
                    parse_path(["plunge_m[1]", "twist_rate_rad_s[0]"][i % 2]).unwrap(),
                    i,
                )
            })
            .collect();
        let mut out = vec![f64::NAN; 70];
        let mut found = vec![false; 70];
        extract(p, &many, &mut out, &mut found);
        assert!(found.iter().all(|&f| f));
        assert!((0..70).all(|i| out[i] == [0.2, 7.0][i % 2]));
        assert!(parse_path("a[x]").is_none());
    }
}
