//! Whether a shared library can share a process with libtorch: read from its ELF dynamic
//! section, without loading it. Used by `build.rs` on the CTranslate2 library that
//! `NARRATED_CT2_LIB` names, and tested in `tests/symbolic.rs`.
//!
//! libtorch bundles and exports MKL and oneDNN. A CTranslate2 built with either exports
//! the same names, and the dynamic linker binds every reference to the first definition
//! loaded, so one library's calls land in the other's copy (the first CI run with the
//! wheel's library: "Parameter 10 was incorrect on entry to SGEMM"). A library marked
//! `DT_SYMBOLIC` (linked `-Bsymbolic`, or marked afterwards by
//! `scripts/mark_symbolic.py`) binds its references inside itself first.

/// What [`inspect`] found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Linkage {
    /// The library binds its own references first (`DT_SYMBOLIC`, or `DF_SYMBOLIC` in
    /// `DT_FLAGS`).
    pub symbolic: bool,
    /// How many names of its dynamic string table are MKL's or oneDNN's.
    pub shared_names: usize,
    /// The first of them, for the message.
    pub example: Option<String>,
}

impl Linkage {
    /// Whether it would bind into libtorch's copies of names both export.
    #[must_use]
    pub fn clashes(&self) -> bool {
        !self.symbolic && self.shared_names > 0
    }
}

/// Name prefixes of MKL and oneDNN, both of which libtorch exports.
const SHARED_PREFIXES: [&str; 3] = ["mkl_", "MKL_", "dnnl_"];

const PT_LOAD: u32 = 1;
const PT_DYNAMIC: u32 = 2;
const DT_NULL: i64 = 0;
const DT_STRTAB: i64 = 5;
const DT_STRSZ: i64 = 10;
const DT_SYMBOLIC: i64 = 16;
const DT_FLAGS: i64 = 30;
const DF_SYMBOLIC: u64 = 0x2;

fn u16_at(b: &[u8], at: usize) -> Result<u16, String> {
    b.get(at..at + 2)
        .map(|s| u16::from_le_bytes([s[0], s[1]]))
        .ok_or_else(|| format!("truncated at byte {at}"))
}

fn u32_at(b: &[u8], at: usize) -> Result<u32, String> {
    b.get(at..at + 4)
        .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
        .ok_or_else(|| format!("truncated at byte {at}"))
}

fn u64_at(b: &[u8], at: usize) -> Result<u64, String> {
    b.get(at..at + 8)
        .map(|s| {
            let mut a = [0u8; 8];
            a.copy_from_slice(s);
            u64::from_le_bytes(a)
        })
        .ok_or_else(|| format!("truncated at byte {at}"))
}

fn index(v: u64) -> Result<usize, String> {
    usize::try_from(v).map_err(|_| format!("offset {v} does not fit in memory"))
}

/// Reads the linkage of a 64-bit little-endian ELF shared library (Linux x86-64 and
/// aarch64, the platforms with a CTranslate2 wheel); `Err` says what is wrong with it.
pub fn inspect(elf: &[u8]) -> Result<Linkage, String> {
    if elf.get(..4) != Some(b"\x7fELF".as_slice())
        || elf.get(4) != Some(&2)
        || elf.get(5) != Some(&1)
    {
        return Err("not a 64-bit little-endian ELF file".into());
    }
    let phoff = index(u64_at(elf, 0x20)?)?;
    let (phentsize, phnum) = (
        usize::from(u16_at(elf, 0x36)?),
        usize::from(u16_at(elf, 0x38)?),
    );
    // (type, file offset, virtual address, size in the file) of every program header.
    let headers = (0..phnum)
        .map(|i| {
            let h = phoff + i * phentsize;
            Ok((
                u32_at(elf, h)?,
                u64_at(elf, h + 8)?,
                u64_at(elf, h + 16)?,
                u64_at(elf, h + 32)?,
            ))
        })
        .collect::<Result<Vec<_>, String>>()?;
    let Some(&(_, dynamic, _, dynamic_size)) = headers.iter().find(|h| h.0 == PT_DYNAMIC) else {
        return Err("no dynamic section: not a shared library".into());
    };
    let (mut symbolic, mut strtab, mut strsz) = (false, None, None);
    let (start, size) = (index(dynamic)?, index(dynamic_size)?);
    for entry in (start..start + size).step_by(16) {
        let tag = u64_at(elf, entry)?.cast_signed();
        let value = u64_at(elf, entry + 8)?;
        match tag {
            DT_NULL => break,
            DT_SYMBOLIC => symbolic = true,
            DT_FLAGS => symbolic |= value & DF_SYMBOLIC != 0,
            DT_STRTAB => strtab = Some(value),
            DT_STRSZ => strsz = Some(value),
            _ => {}
        }
    }
    let (Some(address), Some(strsz)) = (strtab, strsz) else {
        return Err("no dynamic string table".into());
    };
    // The string table is named by its address once loaded: the loadable segment holding
    // it says where that is in the file.
    let Some(&(_, offset, vaddr, _)) = headers
        .iter()
        .find(|h| h.0 == PT_LOAD && (h.2..h.2 + h.3).contains(&address))
    else {
        return Err(format!(
            "dynamic string table at {address:#x} is in no loadable segment"
        ));
    };
    let from = index(offset + (address - vaddr))?;
    let table = elf
        .get(from..from + index(strsz)?)
        .ok_or_else(|| format!("dynamic string table at byte {from} runs past the end"))?;
    let shared: Vec<&[u8]> = table
        .split(|&c| c == 0)
        .filter(|name| {
            SHARED_PREFIXES
                .iter()
                .any(|p| name.starts_with(p.as_bytes()))
        })
        .collect();
    Ok(Linkage {
        symbolic,
        shared_names: shared.len(),
        example: shared
            .first()
            .map(|n| String::from_utf8_lossy(n).into_owned()),
    })
}
