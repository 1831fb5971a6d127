//! A minimal writer (and reader, for tests) of stored (uncompressed) zip archives: the
//! container of NumPy's `.npz` files, which `numpy.load` and `scipy.sparse.load_npz` open.
//!
//! Hand-written rather than the `zip` crate: an `.npz` needs only stored entries, a CRC-32
//! (`crc32fast`, already in the dependency tree through `png`) and three fixed records
//! (PKWARE APPNOTE 6.3: local file header, central directory, end of central directory), about
//! 80 lines, where `zip` brings compression back-ends we never use. Limits: no ZIP64, so every
//! entry and the whole archive must stay below 4 GiB (larger is an I/O error, not a bad file).

use std::io::{Error, ErrorKind, Result, Write};

/// Writes `entries` (name, bytes) as a stored zip archive.
pub fn write_zip(w: &mut dyn Write, entries: &[(&str, &[u8])]) -> Result<()> {
    let big = || {
        Error::new(
            ErrorKind::InvalidInput,
            "npz: archive above 4 GiB (no ZIP64)",
        )
    };
    let mut central = Vec::new();
    let mut offset: u64 = 0;
    for (name, data) in entries {
        let size = u32::try_from(data.len()).map_err(|_| big())?;
        let off = u32::try_from(offset).map_err(|_| big())?;
        let crc = crc32fast::hash(data);
        let name_len = name.len() as u16;
        // Local file header.
        let mut h = Vec::with_capacity(30 + name.len());
        h.extend_from_slice(&0x0403_4b50u32.to_le_bytes());
        h.extend_from_slice(&20u16.to_le_bytes()); // version needed
        h.extend_from_slice(&0u16.to_le_bytes()); // flags
        h.extend_from_slice(&0u16.to_le_bytes()); // method: stored
        h.extend_from_slice(&0u16.to_le_bytes()); // time
        h.extend_from_slice(&0x21u16.to_le_bytes()); // date: 1980-01-01
        h.extend_from_slice(&crc.to_le_bytes());
        h.extend_from_slice(&size.to_le_bytes());
        h.extend_from_slice(&size.to_le_bytes());
        h.extend_from_slice(&name_len.to_le_bytes());
        h.extend_from_slice(&0u16.to_le_bytes()); // extra
        h.extend_from_slice(name.as_bytes());
        w.write_all(&h)?;
        w.write_all(data)?;
        // Central directory record.
        central.extend_from_slice(&0x0201_4b50u32.to_le_bytes());
        central.extend_from_slice(&20u16.to_le_bytes()); // made by
        central.extend_from_slice(&h[4..30]); // shared fields of the local header
        central.extend_from_slice(&0u16.to_le_bytes()); // comment
        central.extend_from_slice(&0u16.to_le_bytes()); // disk
        central.extend_from_slice(&0u16.to_le_bytes()); // internal attributes
        central.extend_from_slice(&0u32.to_le_bytes()); // external attributes
        central.extend_from_slice(&off.to_le_bytes());
        central.extend_from_slice(name.as_bytes());
        offset += h.len() as u64 + data.len() as u64;
    }
    let cd_off = u32::try_from(offset).map_err(|_| big())?;
    let cd_len = u32::try_from(central.len()).map_err(|_| big())?;
    w.write_all(&central)?;
    let count = entries.len() as u16;
    let mut e = Vec::with_capacity(22);
    e.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
    e.extend_from_slice(&0u16.to_le_bytes());
    e.extend_from_slice(&0u16.to_le_bytes());
    e.extend_from_slice(&count.to_le_bytes());
    e.extend_from_slice(&count.to_le_bytes());
    e.extend_from_slice(&cd_len.to_le_bytes());
    e.extend_from_slice(&cd_off.to_le_bytes());
    e.extend_from_slice(&0u16.to_le_bytes());
    w.write_all(&e)
}

/// Reads the entries of a stored zip archive written by [`write_zip`], checking each CRC
/// (through the central directory, as `zipfile` does).
pub fn read_zip(b: &[u8]) -> Result<Vec<(String, Vec<u8>)>> {
    let bad = |m: &str| Error::new(ErrorKind::InvalidData, format!("zip: {m}"));
    let u16_at = |o: usize| -> Result<u16> {
        b.get(o..o + 2)
            .map(|s| u16::from_le_bytes([s[0], s[1]]))
            .ok_or_else(|| bad("truncated"))
    };
    let u32_at = |o: usize| -> Result<u32> {
        b.get(o..o + 4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
            .ok_or_else(|| bad("truncated"))
    };
    let eocd = b.len().checked_sub(22).ok_or_else(|| bad("too short"))?;
    if u32_at(eocd)? != 0x0605_4b50 {
        return Err(bad("no end of central directory"));
    }
    let count = u16_at(eocd + 10)? as usize;
    let mut at = u32_at(eocd + 16)? as usize;
    let mut out = Vec::with_capacity(count);
    for _ in 0..count {
        if u32_at(at)? != 0x0201_4b50 {
            return Err(bad("bad central directory record"));
        }
        let crc = u32_at(at + 16)?;
        let size = u32_at(at + 24)? as usize;
        let name_len = u16_at(at + 28)? as usize;
        let local = u32_at(at + 42)? as usize;
        let name = b
            .get(at + 46..at + 46 + name_len)
            .ok_or_else(|| bad("truncated name"))?;
        let name = String::from_utf8_lossy(name).into_owned();
        let start = local + 30 + u16_at(local + 26)? as usize + u16_at(local + 28)? as usize;
        let data = b
            .get(start..start + size)
            .ok_or_else(|| bad("truncated data"))?;
        if crc32fast::hash(data) != crc {
            return Err(bad("CRC mismatch"));
        }
        out.push((name, data.to_vec()));
        at += 46 + name_len;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_known_crc() {
        // CRC-32 of "123456789" is 0xCBF43926 (the standard check value).
        assert_eq!(crc32fast::hash(b"123456789"), 0xCBF4_3926);
        let mut buf = Vec::new();
        write_zip(&mut buf, &[("a.npy", b"hello"), ("b.npy", b"")]).unwrap();
        let r = read_zip(&buf).unwrap();
        assert_eq!(r[0], ("a.npy".to_string(), b"hello".to_vec()));
        assert_eq!(r[1].1.len(), 0);
        let mut bad = buf.clone();
        bad[30 + 5] ^= 1; // a data byte
        assert!(read_zip(&bad).is_err());
    }
}
