//! The KV cache of incremental decoding, and the attention masks it implies.

use tch::{Device, Kind, Tensor};

/// Keys (after `RoPE`) and values of every layer for the positions seen so far, before
/// the grouped-query repeat: `[B, n_head_kv, T, head_dim]` each; for a batch of
/// left-padded sequences, which of those positions are padding (`[B, T]`, true there),
/// keys no real position attends to; and, where a row's cached keys were moved on
/// ([`super::llama::Llama::repeat_shifted`]), the positions they now stand at (`[B, T]`),
/// which a sliding window measures its distances from.
pub struct KvCache {
    pub(crate) layers: Vec<(Tensor, Tensor)>,
    pub(crate) len: i64,
    pad: Option<Tensor>,
    key_pos: Option<Tensor>,
}

impl KvCache {
    /// An empty cache for `layers` layers.
    pub(crate) fn new(layers: usize) -> Self {
        Self {
            layers: Vec::with_capacity(layers),
            len: 0,
            pad: None,
            key_pos: None,
        }
    }

    /// Positions cached.
    #[must_use]
    pub fn len(&self) -> i64 {
        self.len
    }

    /// Whether nothing is cached yet.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Appends a layer's new keys and values; returns the layer's whole K and V.
    pub(crate) fn append(&mut self, layer: usize, k: Tensor, v: Tensor) -> (Tensor, Tensor) {
        if let Some((ck, cv)) = self.layers.get_mut(layer) {
            *ck = Tensor::cat(&[&*ck, &k], 2);
            *cv = Tensor::cat(&[&*cv, &v], 2);
        } else {
            self.layers.push((k, v));
        }
        let (k, v) = &self.layers[layer];
        (k.shallow_clone(), v.shallow_clone())
    }

    /// Records that the next `t` positions were appended (after every layer's append),
    /// extending the moved key positions, if any, with their own indices.
    pub(crate) fn advance(&mut self, t: i64) {
        if let Some(pos) = &mut self.key_pos {
            let b = pos.size()[0];
            let next = Tensor::arange_start(self.len, self.len + t, (Kind::Int64, pos.device()))
                .unsqueeze(0)
                .expand([b, t], false);
            *pos = Tensor::cat(&[&*pos, &next], 1);
        }
        self.len += t;
    }

    /// The cache of one sequence (batch 1) for a batch of `b` rows that all continue it
    /// (a shared prompt start computed once). Views, not copies: the next append makes
    /// each row its own.
    pub(crate) fn repeat(&self, b: i64) -> Self {
        let rows = |t: &Tensor| t.expand([b, -1], false);
        Self {
            layers: self
                .layers
                .iter()
                .map(|(k, v)| {
                    (
                        k.expand([b, -1, -1, -1], false),
                        v.expand([b, -1, -1, -1], false),
                    )
                })
                .collect(),
            len: self.len,
            pad: self.pad.as_ref().map(rows),
            key_pos: self.key_pos.as_ref().map(rows),
        }
    }

    /// Says that row `i`'s cached keys now stand `shifts[i]` positions later (`[B]`,
    /// int64).
    pub(crate) fn shift_positions(&mut self, shifts: &Tensor) {
        let idx = Tensor::arange(self.len, (Kind::Int64, shifts.device())).unsqueeze(0);
        let base = self.key_pos.take().unwrap_or(idx);
        self.key_pos = Some(base + shifts.unsqueeze(1));
    }

    /// Keeps only batch rows `rows` (`[R]`, int64 indices, in that order) of every
    /// layer, of the padding and of the key positions.
    pub(crate) fn keep_rows(&mut self, rows: &Tensor) {
        for (k, v) in &mut self.layers {
            *k = k.index_select(0, rows);
            *v = v.index_select(0, rows);
        }
        for t in [&mut self.pad, &mut self.key_pos].into_iter().flatten() {
            *t = t.index_select(0, rows);
        }
    }

    /// Forgets every position from `len` on, in every row.
    pub(crate) fn truncate(&mut self, len: i64) {
        for (k, v) in &mut self.layers {
            *k = k.narrow(2, 0, len);
            *v = v.narrow(2, 0, len);
        }
        for t in [&mut self.pad, &mut self.key_pos].into_iter().flatten() {
            *t = t.narrow(1, 0, len);
        }
        self.len = len;
    }

    /// Moves row `i`'s cached positions `shifts[i]` slots later (`[B]`, int64, each
    /// below the length): its last `shifts[i]` positions wrap round to the front, where
    /// they become padding. Keys and values move unchanged, and the key positions with
    /// them; rotating the keys to their new places is the model's part
    /// ([`super::llama::Llama::move_keys_on`]).
    pub(crate) fn roll_rows(&mut self, shifts: &Tensor) {
        let (b, len, device) = (shifts.size()[0], self.len, shifts.device());
        let slots = Tensor::arange(len, (Kind::Int64, device)).unsqueeze(0);
        // Slot t of row i takes what stood at t − shifts[i].
        let from = (&slots - shifts.unsqueeze(1)).remainder(len);
        for (k, v) in &mut self.layers {
            let s = k.size();
            let at = from
                .view([b, 1, len, 1])
                .expand([b, s[1], len, s[3]], false);
            *k = k.gather(2, &at, false);
            *v = v.gather(2, &at, false);
        }
        let wrapped = slots.lt_tensor(&shifts.unsqueeze(1));
        let pad = self
            .pad
            .take()
            .unwrap_or_else(|| Tensor::zeros([b, len], (Kind::Bool, device)));
        self.pad = Some(pad.gather(1, &from, false).logical_or(&wrapped));
        let pos = self
            .key_pos
            .take()
            .unwrap_or_else(|| slots.expand([b, len], false));
        self.key_pos = Some(pos.gather(1, &from, false));
    }

    /// Marks every position up to `len` that has no padding flag yet as real, when the
    /// cache records padding at all.
    pub(crate) fn real_until(&mut self, len: i64) {
        if let Some(p) = &self.pad {
            let (b, have) = (p.size()[0], p.size()[1]);
            if len > have {
                let real = Tensor::zeros([b, len - have], (Kind::Bool, p.device()));
                self.pad = Some(Tensor::cat(&[p, &real], 1));
            }
        }
    }

    /// Marks the next positions of every row: `pad` is `[B, t]`, true at padding.
    pub(crate) fn extend_padding(&mut self, pad: &Tensor) {
        self.pad = Some(match &self.pad {
            Some(p) => Tensor::cat(&[p, pad], 1),
            None => pad.shallow_clone(),
        });
    }

    /// The attention mask of `t` new queries after `past` cached positions, true where a
    /// query must not look: the future, padded keys, and — with a `window` — keys
    /// `window` or more positions back. Every query sees its own key, so that a padded
    /// query's softmax stays finite (its output is never read). `[t, past + t]`, or
    /// `[B, 1, t, past + t]` against scores `[B, H, t, past + t]` when rows differ.
    pub(crate) fn mask(&self, past: i64, t: i64, window: Option<i64>, device: Device) -> Tensor {
        let mut mask = Tensor::ones([t, past + t], (Kind::Bool, device)).triu(1 + past);
        if let Some(w) = window {
            let q = Tensor::arange_start(past, past + t, (Kind::Int64, device));
            // Key positions: their indices, or where moved keys now stand ([B, past + t]).
            let far = if let Some(moved) = &self.key_pos {
                let k = Tensor::cat(
                    &[
                        moved.shallow_clone(),
                        q.unsqueeze(0).expand([moved.size()[0], t], false),
                    ],
                    1,
                );
                // [B, 1, t, past + t]
                (q.view([1, t, 1]) - k.unsqueeze(1)).ge(w).unsqueeze(1)
            } else {
                let k = Tensor::arange(past + t, (Kind::Int64, device));
                (q.unsqueeze(1) - k.unsqueeze(0)).ge(w)
            };
            mask = mask.logical_or(&far);
        }
        let Some(pad) = &self.pad else {
            return mask;
        };
        let own = Tensor::cat(
            &[
                Tensor::zeros([t, past], (Kind::Bool, device)),
                Tensor::eye(t, (Kind::Bool, device)),
            ],
            1,
        );
        let mask = if mask.dim() == 2 {
            mask.unsqueeze(0).unsqueeze(0)
        } else {
            mask
        };
        mask.logical_or(
            &pad.unsqueeze(1)
                .logical_and(&own.logical_not().unsqueeze(0))
                .unsqueeze(1),
        )
    }
}
