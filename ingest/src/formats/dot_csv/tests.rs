use super::*;

const PREAMBLE: &str = "sep=,\nDeviceTag:,DOT-7\nFirmwareVersion:,2.6.0\nOutputRate:,30Hz\nStartTime:,2026-03-02 09:00:00.000 (UTC)\n";

fn row(counter: u64, stf: u64, gyr_x_deg: f32) -> String {
    format!(
        "{counter},{stf},1.000000,0.000000,0.000000,0.000000,0.1,0.2,0.3,0.5,0.25,9.81,{gyr_x_deg},0,0\n"
    )
}

const HEADER: &str = "PacketCounter,SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z,FreeAcc_X,FreeAcc_Y,FreeAcc_Z,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n";

#[test]
fn unwraps_counts_and_converts() {
    let mut text = format!("{PREAMBLE}{HEADER}0,0,0,0,0,0,0,0,0,0,0,0,0,0,0\n");
    // Counter wraps at 65536, SampleTimeFine at 2^32; one packet lost, one duplicated.
    let stf0 = (1u64 << 32) - 40_000;
    text += &row(65_534, stf0, 90.0);
    text += &row(65_535, stf0 + 33_333, 0.0);
    text += &row(65_535, stf0 + 33_333, 0.0);
    text += &row(1, (stf0 + 100_000) & 0xFFFF_FFFF, 0.0);
    let raw = parse(text.as_bytes(), Path::new("dot.csv")).unwrap();
    assert_eq!(raw.device, "DOT-7");
    assert_eq!(raw.metadata["FirmwareVersion"], "2.6.0");
    assert_eq!(raw.stats.declared_rate_hz, Some(30.0));
    assert_eq!(
        raw.groups,
        vec![
            ChannelGroup::Acc,
            ChannelGroup::FreeAcc,
            ChannelGroup::Gyr,
            ChannelGroup::Quat
        ]
    );
    assert_eq!(raw.counter, vec![65_534, 65_535, 65_537]);
    assert_eq!(
        (
            raw.stats.zero_rows,
            raw.stats.duplicates,
            raw.stats.dropped_packets
        ),
        (1, 1, 1)
    );
    assert_eq!(
        raw.stats.gaps,
        vec![Gap {
            after_counter: 65_535,
            missing: 1
        }]
    );
    let t = &raw.device_time_s;
    assert!(
        (t[2] - t[0] - 0.1).abs() < 1e-9,
        "time unwrapped across 2^32 µs: {t:?}"
    );
    assert!(
        (raw.column(ChannelGroup::Gyr, 0).unwrap()[0] - std::f32::consts::FRAC_PI_2).abs() < 1e-6,
        "deg/s → rad/s"
    );
    assert_eq!(raw.column(ChannelGroup::Acc, 2).unwrap()[0], 9.81);
    assert_eq!(raw.source_units["gyr"], "deg/s");
    assert_eq!(raw.warnings.len(), 2, "{:?}", raw.warnings);
}

#[test]
fn euler_variant_extra_columns_and_crlf() {
    let header =
        "PacketCounter,SampleTimeFine,Euler_X,Euler_Y,Euler_Z,Acc_X,Acc_Y,Acc_Z,dv[1],Status\r\n";
    let text = format!(
        "sep=,\r\nDeviceTag:,E1\r\n{header}5,1000,0,0,90,0,0,9.81,0.1,3\r\n6,34333,0,0,90,0,0,9.81,0.1,3\r\n"
    );
    let raw = parse(text.as_bytes(), Path::new("e.csv")).unwrap();
    assert_eq!(raw.groups, vec![ChannelGroup::Acc, ChannelGroup::Quat]);
    let (w, z) = (
        raw.column(ChannelGroup::Quat, 0).unwrap()[0],
        raw.column(ChannelGroup::Quat, 3).unwrap()[0],
    );
    assert!(
        (w - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6
            && (z - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6,
        "yaw 90°"
    );
    assert_eq!(raw.metadata["ignored_columns"], "dv[1],Status");
    assert!((raw.stats.measured_rate_hz.unwrap() - 30.0).abs() < 0.01);
}

#[test]
fn malformed_files_name_file_and_line() {
    let err = |text: String| {
        parse(text.as_bytes(), Path::new("bad.csv"))
            .unwrap_err()
            .to_string()
    };
    let e = err(format!(
        "{PREAMBLE}{HEADER}{}1,33333,1,0,0\n{}",
        row(0, 0, 1.0),
        row(2, 66666, 0.0)
    ));
    assert!(
        e.contains("bad.csv:8") && e.contains("expected 15 fields, found 5"),
        "{e}"
    );
    let e = err(format!(
        "{PREAMBLE}{HEADER}{}",
        row(0, 10, 0.0).replace("9.81", "9,81x")
    ));
    assert!(e.contains("bad.csv:7"), "{e}");
    let e = err(format!(
        "{PREAMBLE}{HEADER}{}",
        row(0, 10, 0.0).replace("9.81", "abc")
    ));
    assert!(
        e.contains("bad.csv:7") && e.contains("`Acc_Z`") && e.contains("abc"),
        "{e}"
    );
    let e = err(format!(
        "{PREAMBLE}{HEADER}{}{}",
        row(0, 50_000, 0.0),
        row(1, 10_000, 0.0)
    ));
    assert!(e.contains("bad.csv:8") && e.contains("goes back"), "{e}");
    let e = err(PREAMBLE.to_owned());
    assert!(e.contains("bad.csv") && e.contains("no header row"), "{e}");
    let e = err(format!("{PREAMBLE}{HEADER}"));
    assert!(e.contains("no data rows"), "{e}");
}

#[test]
fn truncated_last_row_and_nan_are_warnings() {
    let mut text = format!(
        "{PREAMBLE}{HEADER}{}{}",
        row(0, 10, 0.0),
        row(1, 33_343, 0.0).replace("0.25", "NaN")
    );
    text += "2,66676,1.0,0.0";
    let raw = parse(text.as_bytes(), Path::new("t.csv")).unwrap();
    assert_eq!(raw.len(), 2);
    assert_eq!(raw.valid, vec![true, false]);
    let messages: Vec<&str> = raw.warnings.iter().map(|w| w.message.as_str()).collect();
    assert!(
        messages.iter().any(|m| m.contains("truncated last row")),
        "{messages:?}"
    );
    assert!(messages.iter().any(|m| m.contains("NaN")), "{messages:?}");
}

#[test]
fn a_last_row_without_its_line_end_is_dropped_with_a_warning() {
    // Cut at the end of the last row: what is left still parses, but may be cut short.
    let mut text = format!(
        "{PREAMBLE}{HEADER}{}{}",
        row(0, 10, 0.0),
        row(1, 33_343, 0.0)
    );
    text += row(2, 66_676, 0.0).trim_end();
    let raw = parse(text.as_bytes(), Path::new("cut.csv")).unwrap();
    assert_eq!(raw.len(), 2);
    let w: Vec<_> = raw
        .warnings
        .iter()
        .filter(|w| w.message.contains("no line end"))
        .collect();
    assert_eq!(w.len(), 1, "{:?}", raw.warnings);
    assert_eq!(w[0].line, Some(9));
}

#[test]
fn a_group_missing_one_column_says_which() {
    let header = HEADER.replace(",Acc_Y", "");
    let text = format!(
        "{PREAMBLE}{header}{}",
        row(0, 10, 0.0).replacen(",0.25", "", 1)
    );
    let raw = parse(text.as_bytes(), Path::new("h.csv")).unwrap();
    assert!(!raw.groups.contains(&ChannelGroup::Acc));
    let w = raw
        .warnings
        .iter()
        .find(|w| w.message.contains("Acc_Y"))
        .unwrap_or_else(|| panic!("{:?}", raw.warnings));
    assert_eq!((w.file.as_str(), w.line), ("h.csv", Some(6)));
    assert!(w.message.contains("acc"), "{}", w.message);
}

#[test]
fn a_resent_block_is_dropped_and_a_real_reset_is_still_an_error() {
    let rows: Vec<String> = (0..6).map(|k| row(k, 10 + k * 33_333, k as f32)).collect();
    // Rows 2–4 written again after row 5, as a Bluetooth re-send does; then the stream goes on.
    let text = format!(
        "{PREAMBLE}{HEADER}{}{}{}",
        rows.concat(),
        rows[2..5].concat(),
        row(6, 10 + 6 * 33_333, 6.0)
    );
    let raw = parse(text.as_bytes(), Path::new("r.csv")).unwrap();
    assert_eq!(raw.counter, vec![0, 1, 2, 3, 4, 5, 6]);
    assert_eq!(raw.stats.duplicates, 3);
    let w = raw
        .warnings
        .iter()
        .find(|w| w.message.contains("re-sent"))
        .unwrap_or_else(|| panic!("{:?}", raw.warnings));
    assert_eq!(w.line, Some(13));
    assert!(w.message.contains("lines 13–15"), "{}", w.message);
    // Same counters and times but other values: not a re-send.
    let text = format!(
        "{PREAMBLE}{HEADER}{}{}",
        rows.concat(),
        row(2, 10 + 2 * 33_333, 99.0)
    );
    let e = parse(text.as_bytes(), Path::new("r.csv"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("r.csv:13") && e.contains("goes back"), "{e}");
}
