//! The two whisper.cpp hooks the safe whisper-rs API lacks: stopping `whisper_full` after
//! its first encoder pass, and keeping that deliberate stop out of the error log.
//!
//! Why: with a fitted audio context (see [`super::decode`]) whisper.cpp's own seek loop
//! would re-encode a full context for every short tail it has not yet decoded. The
//! decoder drives the seek loop itself instead, one `whisper_full` call per pass, each
//! with a context fitted to what is left. whisper.cpp's `encoder_begin_callback` is the
//! only way to end its loop early; returning `false` there ends `whisper_full` normally,
//! with the first pass's segments kept, and logs one line at error level, which
//! [`install_log_hook`] turns into a debug line.

#![allow(unsafe_code)] // FFI callbacks; every block states what it relies on.

use std::ffi::{CStr, c_char, c_void};
use std::sync::atomic::{AtomicU32, Ordering};
use whisper_rs::whisper_rs_sys as sys;
use whisper_rs::{FullParams, WhisperError, WhisperState, WhisperSysContext, WhisperSysState};

/// The line whisper.cpp logs when the encoder callback ends its loop.
const DELIBERATE_STOP: &str = "encoder_begin_callback returned false";

/// Counts the encoder passes whisper.cpp asks for during one `whisper_full` call.
#[derive(Debug, Default)]
struct Passes(AtomicU32);

unsafe extern "C" fn first_pass_only(
    _: *mut WhisperSysContext,
    _: *mut WhisperSysState,
    user_data: *mut c_void,
) -> bool {
    // SAFETY: `user_data` is the `Passes` that `full_one_pass` owns on its stack for the
    // whole `whisper_full` call; it is only read through an atomic.
    let passes = unsafe { &*user_data.cast::<Passes>() };
    passes.0.fetch_add(1, Ordering::Relaxed) == 0
}

/// Runs `whisper_full` for one encoder pass over `audio` (the segments of that pass stay
/// in `state`); returns whether whisper.cpp wanted another pass.
pub fn full_one_pass(
    state: &mut WhisperState,
    mut params: FullParams,
    audio: &[f32],
) -> Result<bool, WhisperError> {
    let passes = Passes::default();
    // SAFETY: the callback reads `user_data` only as `passes`, which outlives the call
    // below; the params (and with them the pointer) are consumed by that call.
    unsafe {
        params.set_start_encoder_callback(Some(first_pass_only));
        params.set_start_encoder_callback_user_data(std::ptr::from_ref(&passes).cast_mut().cast());
    }
    state.full(params, audio)?;
    Ok(passes.0.load(Ordering::Relaxed) > 1)
}

unsafe extern "C" fn log_to_tracing(
    level: sys::ggml_log_level,
    text: *const c_char,
    _: *mut c_void,
) {
    if text.is_null() {
        return;
    }
    // SAFETY: whisper.cpp passes a NUL-terminated string valid for this call.
    let text = unsafe { CStr::from_ptr(text) }.to_string_lossy();
    let text = text.trim();
    if text.is_empty() {
        return;
    }
    match level {
        sys::ggml_log_level_GGML_LOG_LEVEL_ERROR if !text.contains(DELIBERATE_STOP) => {
            tracing::error!(target: "whisper_cpp", "{text}");
        }
        sys::ggml_log_level_GGML_LOG_LEVEL_WARN => tracing::warn!(target: "whisper_cpp", "{text}"),
        sys::ggml_log_level_GGML_LOG_LEVEL_INFO => tracing::info!(target: "whisper_cpp", "{text}"),
        _ => tracing::debug!(target: "whisper_cpp", "{text}"),
    }
}

/// Routes whisper.cpp's log to `tracing` (target `whisper_cpp`), with the deliberate
/// one-pass stop at debug level. ggml's own log goes through whisper-rs's hook.
pub fn install_log_hook() {
    whisper_rs::install_logging_hooks();
    // SAFETY: `log_to_tracing` is a plain function valid for the program's life and
    // ignores its user data.
    unsafe { sys::whisper_log_set(Some(log_to_tracing), std::ptr::null_mut()) };
}
