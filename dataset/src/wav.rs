//! 16-bit PCM mono WAV, the audio format of raw recorders and of the session store.

/// The rate a session store keeps its `audio.wav` at (what speech recognition expects), Hz.
pub const SESSION_AUDIO_RATE: u32 = 16_000;

/// Encodes 16-bit PCM mono samples as a WAV file.
#[must_use]
pub fn encode_pcm16(samples: &[i16], rate: u32) -> Vec<u8> {
    let data_len = (samples.len() * 2) as u32;
    let mut b = Vec::with_capacity(44 + samples.len() * 2);
    for part in [
        &b"RIFF"[..],
        &(36 + data_len).to_le_bytes(),
        b"WAVEfmt ",
        &16u32.to_le_bytes(),
        &1u16.to_le_bytes(), // PCM
        &1u16.to_le_bytes(), // mono
        &rate.to_le_bytes(),
        &(rate * 2).to_le_bytes(),
        &2u16.to_le_bytes(),
        &16u16.to_le_bytes(),
        b"data",
        &data_len.to_le_bytes(),
    ] {
        b.extend_from_slice(part);
    }
    for s in samples {
        b.extend_from_slice(&s.to_le_bytes());
    }
    b
}

/// Decodes a 16-bit PCM mono WAV into samples in [−1, 1) and the rate; tolerates the
/// unknown data length of a WAV stream (espeak-ng `--stdout`). `None` for anything else.
#[must_use]
pub fn decode_pcm16_mono(bytes: &[u8]) -> Option<(Vec<f32>, f64)> {
    if bytes.len() < 12 || &bytes[..4] != b"RIFF" || &bytes[8..12] != b"WAVE" {
        return None;
    }
    let (mut pos, mut rate, mut ok) = (12usize, 0u32, false);
    while pos + 8 <= bytes.len() {
        let id = &bytes[pos..pos + 4];
        let len = u32::from_le_bytes(bytes[pos + 4..pos + 8].try_into().ok()?) as usize;
        let body = pos + 8;
        if id == b"fmt " {
            let fmt = bytes.get(body..body + 16)?;
            let channels = u16::from_le_bytes([fmt[2], fmt[3]]);
            rate = u32::from_le_bytes(fmt[4..8].try_into().ok()?);
            let bits = u16::from_le_bytes([fmt[14], fmt[15]]);
            ok = channels == 1 && bits == 16 && u16::from_le_bytes([fmt[0], fmt[1]]) == 1;
        } else if id == b"data" {
            let end = body.saturating_add(len).min(bytes.len());
            let samples = bytes[body..end]
                .chunks_exact(2)
                .map(|c| f32::from(i16::from_le_bytes([c[0], c[1]])) / 32768.0)
                .collect();
            return ok.then_some((samples, f64::from(rate)));
        }
        pos = body.saturating_add(len).saturating_add(len & 1);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_rejects_other_files() {
        let samples: Vec<i16> = (0..100).map(|i| (i * 300 - 15000) as i16).collect();
        let (back, rate) = decode_pcm16_mono(&encode_pcm16(&samples, 16_000)).unwrap();
        assert_eq!(rate, 16_000.0);
        assert_eq!(back.len(), 100);
        assert!((back[0] - (-15000.0 / 32768.0)).abs() < 1e-6);
        assert!(decode_pcm16_mono(b"RIFF....WAVEjunk").is_none());
    }
}
