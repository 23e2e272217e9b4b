//! The build script's check of the CTranslate2 library ([`symbolic::inspect`]) on the
//! library this crate links (set-up's, marked) and on copies of it changed byte by byte.

#![allow(clippy::unwrap_used, clippy::expect_used)] // a test: a panic is its failure report

#[path = "../build/symbolic.rs"]
mod symbolic;

/// The linked library's bytes (build.rs names it).
fn linked() -> Vec<u8> {
    fs_err::read(env!("NARRATED_CT2_LIB_FILE")).unwrap()
}

/// Byte offset of the dynamic entry tagged `tag`, where there is one.
fn entry(elf: &[u8], tag: i64) -> Option<usize> {
    let word = |at: usize| u64::from_le_bytes(elf[at..at + 8].try_into().unwrap());
    let half = |at: usize| usize::from(u16::from_le_bytes([elf[at], elf[at + 1]]));
    let phoff = usize::try_from(word(0x20)).unwrap();
    let (size, count) = (half(0x36), half(0x38));
    let dynamic = (0..count)
        .map(|i| phoff + i * size)
        .find(|&h| u32::from_le_bytes(elf[h..h + 4].try_into().unwrap()) == 2)?;
    let (start, len) = (
        usize::try_from(word(dynamic + 8)).unwrap(),
        usize::try_from(word(dynamic + 32)).unwrap(),
    );
    (start..start + len)
        .step_by(16)
        .find(|&e| word(e).cast_signed() == tag)
}

#[test]
fn the_marked_wheel_library_passes_and_the_same_unmarked_is_refused() {
    let elf = linked();
    let found = symbolic::inspect(&elf).unwrap();
    // The wheel's library bundles MKL and oneDNN (libtorch exports 1 875 of the same names).
    assert!(found.symbolic, "{found:?}");
    assert!(found.shared_names > 1000, "{found:?}");
    assert!(!found.clashes());
    // Set-up's mark undone: the entry back to DT_RELACOUNT.
    let mut unmarked = elf.clone();
    let at = entry(&elf, 16).expect("no DT_SYMBOLIC entry in the marked library");
    unmarked[at..at + 8].copy_from_slice(&0x6FFF_FFF9_i64.to_le_bytes());
    let found = symbolic::inspect(&unmarked).unwrap();
    assert!(!found.symbolic && found.clashes(), "{found:?}");
    let example = found.example.unwrap();
    assert!(
        ["mkl_", "MKL_", "dnnl_"]
            .iter()
            .any(|p| example.starts_with(p)),
        "{example}"
    );
    // DF_SYMBOLIC in DT_FLAGS says the same as the entry.
    let mut flagged = unmarked;
    flagged[at..at + 8].copy_from_slice(&30_i64.to_le_bytes());
    flagged[at + 8..at + 16].copy_from_slice(&2_u64.to_le_bytes());
    assert!(symbolic::inspect(&flagged).unwrap().symbolic);
}

#[test]
fn what_is_no_shared_library_is_named_not_passed() {
    assert_eq!(
        symbolic::inspect(b"PK\x03\x04 a wheel, not its library").unwrap_err(),
        "not a 64-bit little-endian ELF file"
    );
    let elf = linked();
    let cut = symbolic::inspect(&elf[..4096]).unwrap_err();
    assert!(
        cut.contains("truncated") || cut.contains("past the end"),
        "{cut}"
    );
}
