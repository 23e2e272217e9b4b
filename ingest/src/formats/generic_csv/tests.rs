use super::*;
use std::fmt::Write as _;

fn mapping(delimiter: char, header_row: usize) -> CsvMapping {
    toml::from_str(&format!(
        "delimiter = \"{delimiter}\"\nheader_row = {header_row}\ntime_column = \"t, ms\"\n\
         time_unit = \"ms\"\n[channels.acc]\ncolumns = [\"ax\", \"ay\", \"az\"]\nunit = \"g\"\n"
    ))
    .unwrap()
}

#[test]
fn quoted_cells_and_metadata_lines_above_the_header() {
    // Split by hand, the quoted header name holding the delimiter was two columns, and
    // the metadata line's unbalanced quote would have swallowed the file.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("wrist.csv");
    let text = "exported by \"lab tool, v2\nsubject: 7\n\"t, ms\",ax,ay,az,note\n\
                0,0,0,1,\"start, sitting\"\n33.3,0,0,1,\"two\nlines\"\n\n66.7,0,0,1,\n";
    fs_err::write(&path, text).unwrap();
    let raw = read(&path, &mapping(',', 3)).unwrap().remove(0);
    assert_eq!(raw.stats.rows, 3);
    assert!((raw.device_time_s[2] - 0.0667).abs() < 1e-9);
    assert!(
        (raw.columns[2][1] - 9.806_65).abs() < 1e-4,
        "{:?}",
        raw.columns
    );

    let bad = "\"t, ms\";ax;ay;az\n0;0;0;1\n33;0;x;1\n";
    fs_err::write(&path, bad).unwrap();
    let err = read(&path, &mapping(';', 1)).unwrap_err().to_string();
    assert!(err.contains("wrist.csv:3") && err.contains("`x`"), "{err}");
}

#[test]
fn a_file_without_a_time_column_declares_its_rate() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("phone.csv");
    fs_err::write(
        &path,
        "acc-x,acc-y,acc-z,label\n0.9,-0.1,0.5,-1\n0.9,-0.1,0.5,-1\n1,0,0,5\n",
    )
    .unwrap();
    let mapping_path = dir.path().join("imu_format.toml");
    let write = |text: &str| fs_err::write(&mapping_path, text).unwrap();
    let acc = "[channels.acc]\ncolumns = [\"acc-x\", \"acc-y\", \"acc-z\"]\nunit = \"g\"\n";
    write(&format!("sample_rate_hz = 50.0\n{acc}"));
    let raw = read(&path, &CsvMapping::load(&mapping_path).unwrap())
        .unwrap()
        .remove(0);
    assert_eq!(raw.device_time_s, vec![0.0, 0.02, 0.04]);
    assert_eq!(raw.stats.measured_rate_hz.map(f64::round), Some(50.0));
    assert_eq!(raw.stats.declared_rate_hz, Some(50.0));
    assert!(raw.stats.gaps.is_empty() && raw.warnings.is_empty());

    for (text, needle) in [
        (
            format!("sample_rate_hz = 50.0\ntime_column = \"t\"\ntime_unit = \"s\"\n{acc}"),
            "either time_column",
        ),
        (acc.to_owned(), "either time_column"),
        (format!("sample_rate_hz = 0.0\n{acc}"), "rate > 0"),
        (format!("time_column = \"t\"\n{acc}"), "needs a time_unit"),
    ] {
        write(&text);
        let err = CsvMapping::load(&mapping_path).unwrap_err().to_string();
        assert!(
            err.contains("imu_format.toml") && err.contains(needle),
            "{err}"
        );
    }
}

#[test]
fn a_public_layout_reads_as_it_is_milli_g_and_a_datetime_clock() {
    // 64 Hz with times rounded to the millisecond, values in milli-g: the median step
    // (16 ms) would say 62.5 Hz.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("wrist.csv");
    let mut text = String::from("time,x,y,z\n");
    for k in 0..640u32 {
        let ms = (f64::from(k) * 1000.0 / 64.0).round() as u32 + 280_000;
        let _ = writeln!(
            text,
            "1970-01-01 00:{:02}:{:02}.{:03},0,0,1000",
            ms / 60_000,
            ms / 1000 % 60,
            ms % 1000
        );
    }
    fs_err::write(&path, &text).unwrap();
    let mapping: CsvMapping = toml::from_str(
        "time_column = \"time\"\ntime_unit = \"iso8601\"\n[channels.acc]\n\
         columns = [\"x\", \"y\", \"z\"]\nunit = \"mg\"\n",
    )
    .unwrap();
    let raw = read(&path, &mapping).unwrap().remove(0);
    assert_eq!(raw.stats.rows, 640);
    assert!((raw.device_time_s[0] - 280.0).abs() < 1e-9);
    assert!((raw.stats.measured_rate_hz.unwrap() - 64.0).abs() < 0.05);
    assert!(raw.stats.gaps.is_empty());
    assert!((raw.columns[2][0] - 9.806_65).abs() < 1e-4);

    // Raw counts with a scale; a cell that is no datetime names its line and column.
    let mapping: CsvMapping = toml::from_str(
        "time_column = \"time\"\ntime_unit = \"iso8601\"\n[channels.acc]\n\
         columns = [\"x\", \"y\", \"z\"]\nunit = \"g\"\nscale = 0.001\n",
    )
    .unwrap();
    assert!((read(&path, &mapping).unwrap()[0].columns[2][5] - 9.806_65).abs() < 1e-4);
    fs_err::write(&path, text.replacen("1970-01-01 00:04:40.016", "soon", 1)).unwrap();
    let err = read(&path, &mapping).unwrap_err().to_string();
    assert!(
        err.contains("wrist.csv:3") && err.contains("`soon`"),
        "{err}"
    );
}

#[test]
fn several_devices_in_one_file_share_its_clock() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("recording.csv");
    fs_err::write(
        &path,
        "t,wx,wy,wz,hx,hy,hz\n0,0,0,1000,0,0,-1000\n10,0,0,1000,0,0,-1000\n20,0,0,x,0,0,0\n",
    )
    .unwrap();
    let mapping_path = dir.path().join("imu_format.toml");
    let device = |tag: &str, p: &str| {
        format!(
            "[devices.{tag}.channels.acc]\ncolumns = [\"{p}x\", \"{p}y\", \"{p}z\"]\nunit = \"mg\"\n"
        )
    };
    let head = "time_column = \"t\"\ntime_unit = \"ms\"\n";
    fs_err::write(
        &mapping_path,
        format!("{head}{}{}", device("wrist", "w"), device("hip", "h")),
    )
    .unwrap();
    let mapping = CsvMapping::load(&mapping_path).unwrap();
    let err = read(&path, &mapping).unwrap_err().to_string();
    assert!(
        err.contains("recording.csv:4") && err.contains("`wz`"),
        "{err}"
    );
    fs_err::write(
        &path,
        "t,wx,wy,wz,hx,hy,hz\n0,0,0,1000,0,0,-1000\n10,0,0,1000,0,0,-1000\n",
    )
    .unwrap();
    let raws = read(&path, &mapping).unwrap();
    let tags: Vec<&str> = raws.iter().map(|r| r.device.as_str()).collect();
    assert_eq!(tags, ["hip", "wrist"]);
    assert!((raws[0].columns[2][0] + 9.806_65).abs() < 1e-4);
    assert!((raws[1].columns[2][1] - 9.806_65).abs() < 1e-4);
    assert_eq!(raws[0].device_time_s, raws[1].device_time_s);
    assert!(
        raws.iter()
            .all(|r| r.clock == Some(path.display().to_string()))
    );

    // Both forms at once, or neither, is refused.
    let acc = "[channels.acc]\ncolumns = [\"wx\", \"wy\", \"wz\"]\nunit = \"g\"\n";
    for text in [
        format!("{head}{acc}{}", device("hip", "h")),
        head.to_owned(),
    ] {
        fs_err::write(&mapping_path, text).unwrap();
        let err = CsvMapping::load(&mapping_path).unwrap_err().to_string();
        assert!(err.contains("either [channels]"), "{err}");
    }
}

#[test]
fn every_example_mapping_loads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/imu_format");
    let mut seen = 0;
    for entry in fs_err::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let m = CsvMapping::load(&path).unwrap_or_else(|e| panic!("{e}"));
            assert!(!m.device_list("file").is_empty());
            seen += 1;
        }
    }
    assert_eq!(seen, 3);
}
