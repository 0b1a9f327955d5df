//! A bounded reader of ROS 2 CDR payloads (MCAP message encoding `cdr`): the 4-byte
//! encapsulation header picks the byte order (`00 00` CDR_BE, `00 01` CDR_LE, what every ROS 2
//! middleware writes), primitives are aligned to their size counted from the end of the header,
//! strings and sequences carry a `uint32` length. Every length is checked against the bytes left before
//! anything is allocated.

/// Reads one CDR payload front to back.
#[derive(Debug)]
pub struct CdrReader<'a> {
    data: &'a [u8],
    /// Offset into `data`, counted from the end of the encapsulation header.
    pos: usize,
    little_endian: bool,
}

impl<'a> CdrReader<'a> {
    /// A reader past the encapsulation header of `payload`.
    pub fn new(payload: &'a [u8]) -> Result<Self, String> {
        let Some((header, data)) = payload.split_first_chunk::<4>() else {
            return Err(format!(
                "CDR payload of {} bytes has no encapsulation header",
                payload.len()
            ));
        };
        let little_endian = match [header[0], header[1]] {
            [0, 0] => false,
            [0, 1] => true,
            other => {
                return Err(format!(
                    "CDR encapsulation {:02x}{:02x} is neither CDR_BE (0000) nor CDR_LE (0001)",
                    other[0], other[1]
                ));
            }
        };
        Ok(Self {
            data,
            pos: 0,
            little_endian,
        })
    }

    fn align(&mut self, size: usize) -> Result<(), String> {
        let padded = self.pos.div_ceil(size) * size;
        if padded > self.data.len() {
            return Err(self.short(padded - self.pos));
        }
        self.pos = padded;
        Ok(())
    }

    fn short(&self, need: usize) -> String {
        format!(
            "CDR payload ends at byte {}: {need} more bytes needed",
            self.data.len()
        )
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.data.len())
            .ok_or_else(|| self.short(n))?;
        let out = &self.data[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    fn fixed<const N: usize>(&mut self) -> Result<[u8; N], String> {
        self.align(N)?;
        let b = self.take(N)?;
        let mut out = [0u8; N];
        out.copy_from_slice(b);
        if !self.little_endian {
            out.reverse();
        }
        Ok(out)
    }

    pub fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }

    pub fn u32(&mut self) -> Result<u32, String> {
        self.fixed::<4>().map(u32::from_le_bytes)
    }

    pub fn i32(&mut self) -> Result<i32, String> {
        self.fixed::<4>().map(i32::from_le_bytes)
    }

    pub fn f64(&mut self) -> Result<f64, String> {
        self.fixed::<8>().map(f64::from_le_bytes)
    }

    /// A sequence length, refused when its elements could not fit in the bytes left.
    fn length(&mut self, element_bytes: usize) -> Result<usize, String> {
        let n = self.u32()? as usize;
        let left = self.data.len() - self.pos;
        if n.saturating_mul(element_bytes) > left {
            return Err(format!(
                "CDR sequence of {n} × {element_bytes} bytes, only {left} left"
            ));
        }
        Ok(n)
    }

    /// A string: length including the terminating NUL, bytes, NUL.
    pub fn string(&mut self) -> Result<String, String> {
        let n = self.length(1)?;
        let bytes = self.take(n)?;
        let text = match bytes.split_last() {
            Some((0, text)) => text,
            // Some writers omit the NUL of an empty string.
            None => &[][..],
            Some(_) => return Err("CDR string without its terminating NUL".into()),
        };
        String::from_utf8(text.to_vec()).map_err(|e| format!("CDR string is not UTF-8: {e}"))
    }

    /// A `uint8[]` (or `byte[]`): borrowed, not copied.
    pub fn bytes(&mut self) -> Result<&'a [u8], String> {
        let n = self.length(1)?;
        self.take(n)
    }

    /// A `float64[]`.
    pub fn f64_seq(&mut self) -> Result<Vec<f64>, String> {
        let n = self.length(8)?;
        (0..n).map(|_| self.f64()).collect()
    }

    /// A `float64[N]`.
    pub fn f64_array<const N: usize>(&mut self) -> Result<[f64; N], String> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn reads_aligned_values_in_both_byte_orders() {
        // u8 1, pad 3, u32 7, f64 1.5 (at offset 8), string "ab".
        let mut le = vec![0, 1, 0, 0, 1, 0, 0, 0, 7, 0, 0, 0];
        le.extend_from_slice(&1.5f64.to_le_bytes());
        le.extend_from_slice(&[3, 0, 0, 0, b'a', b'b', 0]);
        let mut r = CdrReader::new(&le).unwrap();
        assert_eq!(r.u8().unwrap(), 1);
        assert_eq!(r.u32().unwrap(), 7);
        assert_eq!(r.f64().unwrap(), 1.5);
        assert_eq!(r.string().unwrap(), "ab");

        let mut be = vec![0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 7];
        be.extend_from_slice(&1.5f64.to_be_bytes());
        let mut r = CdrReader::new(&be).unwrap();
        assert_eq!(r.u8().unwrap(), 1);
        assert_eq!(r.u32().unwrap(), 7);
        assert_eq!(r.f64().unwrap(), 1.5);
    }

    #[test]
    fn lengths_past_the_end_are_errors_not_allocations() {
        let mut huge = vec![0, 1, 0, 0];
        huge.extend_from_slice(&u32::MAX.to_le_bytes());
        let e = CdrReader::new(&huge).unwrap().bytes().unwrap_err();
        assert!(e.contains("only 0 left"), "{e}");
        assert!(CdrReader::new(&huge).unwrap().f64_seq().is_err());
        assert!(CdrReader::new(&[0, 1]).is_err());
        assert!(CdrReader::new(&[9, 9, 0, 0]).unwrap_err().contains("0909"));
        let mut r = CdrReader::new(&[0, 1, 0, 0, 5]).unwrap();
        r.u8().unwrap();
        assert!(r.u32().is_err());
    }
}
