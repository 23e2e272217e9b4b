"""Reads a simulated raw session folder with independent readers and prints JSON:
- every DOT CSV with Python's csv module (preamble, header, rows);
- imu.mcap with the official `mcap` + `mcap-ros2-support` packages (decoded messages);
- audio.wav with the `wave` module (rate, frames, samples around given instants).
"""
import csv
import json
import pathlib
import sys
import wave

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header_at = next(i for i, r in enumerate(rows) if r and r[0] == "PacketCounter")
    preamble = {r[0].rstrip(":"): r[1] for r in rows[:header_at] if len(r) >= 2}
    data = [r for r in rows[header_at + 1 :] if r]
    return {
        "sep_line": rows[0] == ["sep="] or rows[0] == ["sep=", ""],
        "preamble": preamble,
        "header": rows[header_at],
        "n_rows": len(data),
        "first": data[0],
        "rows_by_counter": {r[0]: r for r in data[1:200]},
        "counters": [int(r[0]) for r in data],
        "sample_time_fine": [int(r[1]) for r in data],
    }


def read_mcap(path):
    out = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for schema, channel, message, ros in reader.iter_decoded_messages():
            t = out.setdefault(channel.topic, {"n": 0, "schema": schema.name, "encoding": channel.message_encoding, "first": []})
            t["n"] += 1
            if len(t["first"]) < 200:
                t["first"].append(
                    {
                        "log_time": message.log_time,
                        "stamp": [ros.header.stamp.sec, ros.header.stamp.nanosec],
                        "frame_id": ros.header.frame_id,
                        "acc": [ros.linear_acceleration.x, ros.linear_acceleration.y, ros.linear_acceleration.z],
                        "gyr": [ros.angular_velocity.x, ros.angular_velocity.y, ros.angular_velocity.z],
                        "quat": [ros.orientation.w, ros.orientation.x, ros.orientation.y, ros.orientation.z],
                    }
                )
    return {"topics": out, "message_count": summary.statistics.message_count}


def main():
    root = pathlib.Path(sys.argv[1])
    result = {"csv": {}, "mcap": None, "wav": None}
    for p in sorted((root / "imu").glob("*.csv")) if (root / "imu").exists() else []:
        result["csv"][p.stem] = read_csv(p)
    if (root / "imu.mcap").exists():
        result["mcap"] = read_mcap(root / "imu.mcap")
    if (root / "audio.wav").exists():
        with wave.open(str(root / "audio.wav")) as w:
            result["wav"] = {"rate": w.getframerate(), "channels": w.getnchannels(), "width": w.getsampwidth(), "frames": w.getnframes()}
    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main()
