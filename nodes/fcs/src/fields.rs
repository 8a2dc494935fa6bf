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

#[derive(Debug, Clone, Copy)]
enum At {
    Field(&'static str),
    Index(usize),
}

/// Writes the value of each wanted path into `out[slot]`; returns, per wanted path,
/// whether it was found.
pub fn extract<T: Serialize>(
    value: &T,
    wanted: &[(Vec<Seg>, usize)],
    out: &mut [f64],
    found: &mut [bool],
) {
    let mut w = Walker {
        path: Vec::with_capacity(4),
        wanted,
        out,
        found,
    };
    // The walker never fails: its error type exists only to satisfy serde.
    let _ = value.serialize(&mut w);
}

struct Walker<'a> {
    path: Vec<At>,
    wanted: &'a [(Vec<Seg>, usize)],
    out: &'a mut [f64],
    found: &'a mut [bool],
}

impl Walker<'_> {
    fn leaf(&mut self, v: f64) {
        for (i, (p, slot)) in self.wanted.iter().enumerate() {
            if p.len() == self.path.len()
                && p.iter().zip(&self.path).all(|(a, b)| match (a, b) {
                    (Seg::Field(x), At::Field(y)) => x == y,
                    (Seg::Index(x), At::Index(y)) => x == y,
                    _ => false,
                })
            {
                self.out[*slot] = v;
                self.found[i] = true;
            }
        }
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
            self.leaf(v as f64);
            Ok(())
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
        self.w.path.push(At::Index(self.i));
        let r = v.serialize(&mut *self.w);
        self.w.path.pop();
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
        self.path.push(At::Field(key));
        let r = v.serialize(&mut **self);
        self.path.pop();
        r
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
        self.path.push(At::Field(key));
        let r = v.serialize(&mut **self);
        self.path.pop();
        r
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
        assert!(parse_path("a[x]").is_none());
    }
}
