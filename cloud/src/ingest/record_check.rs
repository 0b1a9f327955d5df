//! Length checks of the MCAP records ingest parses, done before the `mcap` crate's parser sees
//! them: its parser reserves a string's or map's declared length up front, so a corrupt length
//! field (say `u32::MAX`) would allocate gigabytes. Every length must fit in its record.

/// Walks a record's fields, refusing any length that runs past its end.
struct Walk<'a> {
    data: &'a [u8],
    pos: usize,
}

impl Walk<'_> {
    fn skip(&mut self, n: u64, what: &str) -> Result<(), String> {
        let left = (self.data.len() - self.pos) as u64;
        if n > left {
            return Err(format!(
                "{what} of {n} bytes at byte {} runs past the record's {} bytes",
                self.pos,
                self.data.len()
            ));
        }
        self.pos += n as usize;
        Ok(())
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let start = self.pos;
        self.skip(4, what)?;
        let mut b = [0u8; 4];
        b.copy_from_slice(&self.data[start..start + 4]);
        Ok(u32::from_le_bytes(b))
    }

    /// A `uint32` length and that many bytes (string, bytes).
    fn prefixed(&mut self, what: &str) -> Result<(), String> {
        let n = self.u32(what)?;
        self.skip(u64::from(n), what)
    }

    /// A string → string map: `uint32` byte length, then key / value strings.
    fn string_map(&mut self) -> Result<(), String> {
        let n = u64::from(self.u32("map")?);
        let start = self.pos;
        self.skip(n, "map")?;
        let mut inner = Walk {
            data: &self.data[start..self.pos],
            pos: 0,
        };
        while inner.pos < inner.data.len() {
            inner.prefixed("map key")?;
            inner.prefixed("map value")?;
        }
        Ok(())
    }
}

/// Opcodes ingest parses.
pub const SCHEMA: u8 = 0x03;
pub const CHANNEL: u8 = 0x04;
pub const MESSAGE: u8 = 0x05;
pub const METADATA: u8 = 0x0C;

/// Checks the lengths inside a Schema, Channel, Message or Metadata record.
pub fn check_record(opcode: u8, data: &[u8]) -> Result<(), String> {
    let mut w = Walk { data, pos: 0 };
    match opcode {
        SCHEMA => {
            w.skip(2, "schema id")?;
            w.prefixed("schema name")?;
            w.prefixed("schema encoding")?;
            w.prefixed("schema data")
        }
        CHANNEL => {
            w.skip(4, "channel ids")?;
            w.prefixed("topic")?;
            w.prefixed("message encoding")?;
            w.string_map()
        }
        MESSAGE => w.skip(22, "message header"),
        METADATA => {
            w.prefixed("metadata name")?;
            w.string_map()
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_huge_string_length_is_refused_before_parsing() {
        // Metadata: name "ab", map of one entry {"k": "v"}.
        let mut good = vec![2, 0, 0, 0, b'a', b'b', 10, 0, 0, 0];
        good.extend_from_slice(&[1, 0, 0, 0, b'k', 1, 0, 0, 0, b'v']);
        check_record(METADATA, &good).unwrap();
        let mut bad = good.clone();
        bad[0..4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(
            check_record(METADATA, &bad)
                .unwrap_err()
                .contains("metadata name")
        );
        let mut bad = good.clone();
        bad[10..14].copy_from_slice(&9u32.to_le_bytes());
        assert!(
            check_record(METADATA, &bad)
                .unwrap_err()
                .contains("map key")
        );
        assert!(check_record(MESSAGE, &[0; 21]).is_err());
    }
}
