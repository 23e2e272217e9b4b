//! The run's closing pass over the kept weights: validation and test captions scored
//! (beside the nearest-neighbour captioner), the test captions written, and a joint run's
//! segmenter folder.

use super::data::Data;
use super::run::{CaptionLine, EpochMetrics, TrainState};
use crate::Result;
use crate::narrator::align::{BankRetrieval, Batcher, CaptionBank};
use crate::narrator::classes::ClassMapper;
use crate::narrator::departures;
use crate::narrator::events::CaptionEvent;
use crate::narrator::joint::Stage2;
use crate::narrator::memory::Memory;
use crate::narrator::model::Narrator;
use crate::narrator::retrieval::{candidate_pool, retrieval};
use crate::narrator::score::{CaptionScores, Captioner, closed_set, score, spread};
use crate::nn::run::log_bytes;
use crate::segmenter::data::Timeline;
use crate::segmenter::model::Segmenter;
use crate::segmenter::train::{self as seg_train, Parts};
use narrated_dataset::Progress;
use narrated_eval::metrics::bertscore::BertScoreConfig;
use narrated_eval::text::TextEncoder;
use std::path::Path;
use tch::nn::VarStore;

/// The closing captions: validation and test events (`report_events` of each when set),
/// scored; the test captions written to `captions.jsonl`.
pub(super) fn close(
    captioner: &Captioner<'_>,
    memory: &Memory,
    encoder: &TextEncoder,
    data: &Data,
    out: &Path,
    n: usize,
    progress: &dyn Progress,
) -> Result<(CaptionScores, Option<CaptionScores>, BertScoreConfig)> {
    let (val_all, test_all) = (spread(&data.parts[1], n), spread(&data.parts[2], n));
    progress.start(
        "captioning validation and test events",
        Some((val_all.len() + test_all.len()) as u64),
    );
    let mapper = ClassMapper::new(&data.taxonomy, Some(encoder))?;
    let probe = crate::narrator::probe::ProbeInput {
        timelines: &data.timelines.sessions,
        chunk_s: captioner.chunk_s,
        max_chunks: captioner.max_chunks,
        codebook: captioner.codebook,
    };
    let dependence = crate::narrator::dependence::measure(captioner, &val_all)?;
    let val_captions = captioner.caption(&val_all, progress)?;
    let (mut validation, bertscore) = score(encoder, &val_all, &val_captions)?;
    validation.closed_set = closed_set(&mapper, &data.taxonomy, &val_all, &val_captions)?;
    let pool = candidate_pool(&data.parts[1]);
    validation.retrieval = retrieval(encoder, &pool, &val_all, &val_captions)?;
    validation.sensor_dependence = dependence;
    validation.token_probe = probe.score(&data.taxonomy, &data.parts[0], &val_all)?;
    nearest(
        memory,
        encoder,
        &mapper,
        data,
        (&val_all, &val_captions),
        &mut validation,
    )?;
    let test = if test_all.is_empty() {
        None
    } else {
        let captions = captioner.caption(&test_all, progress)?;
        write_captions(out, &data.timelines.sessions, &test_all, &captions)?;
        let mut scores = score(encoder, &test_all, &captions)?.0;
        scores.closed_set = closed_set(&mapper, &data.taxonomy, &test_all, &captions)?;
        let pool = candidate_pool(&data.parts[2]);
        scores.retrieval = retrieval(encoder, &pool, &test_all, &captions)?;
        scores.token_probe = probe.score(&data.taxonomy, &data.parts[0], &test_all)?;
        nearest(
            memory,
            encoder,
            &mapper,
            data,
            (&test_all, &captions),
            &mut scores,
        )?;
        if let Some(c) = scores
            .closed_set
            .as_mut()
            .filter(|_| !data.held_out.is_empty())
        {
            // Every test event of a held-out class, whatever `report_events` spread.
            let held: Vec<CaptionEvent> = data.parts[2]
                .iter()
                .filter(|e| e.class.as_ref().is_some_and(|k| data.held_out.contains(k)))
                .cloned()
                .collect();
            let captions = captioner.caption(&held, progress)?;
            c.held_out = Some(crate::narrator::score::held_out(
                &mapper,
                &data.taxonomy,
                &held,
                &captions,
                &data.held_out,
            )?);
        }
        Some(scores)
    };
    progress.finish();
    Ok((validation, test, bertscore))
}

/// The nearest-neighbour captioner's scores on `events` into `scores`, with the model's
/// `captions`' departures from it.
pub(super) fn nearest(
    memory: &Memory,
    encoder: &TextEncoder,
    mapper: &ClassMapper<'_>,
    data: &Data,
    (events, captions): (&[CaptionEvent], &[String]),
    scores: &mut CaptionScores,
) -> Result<()> {
    let near = memory.nearest(&data.timelines.sessions, events);
    let mut nearest = score(encoder, events, &near)?.0;
    nearest.closed_set = closed_set(mapper, &data.taxonomy, events, &near)?;
    scores.departures = Some(departures::measure(
        mapper,
        &data.taxonomy,
        events,
        captions,
        &near,
    )?);
    scores.nearest = Some(Box::new(nearest));
    Ok(())
}

/// `RUN/segmenter/` of a joint run's kept weights, with stage 2's view of the run's
/// state (the kept epoch's validation mAP as its best).
pub(super) fn close_segmenter(
    stage2: &Stage2<'_>,
    model: &Segmenter,
    vs: &VarStore,
    split: &Parts,
    (state, log): (&TrainState, &[EpochMetrics]),
    out: &Path,
    progress: &dyn Progress,
) -> Result<seg_train::TrainReport> {
    progress.start(
        "the jointly trained segmenter: threshold on validation, scores",
        None,
    );
    let seg_state = seg_train::TrainState {
        epochs: state.epochs,
        steps: state.steps,
        best: log
            .get(state.best_epoch.saturating_sub(1))
            .and_then(|m| m.val_map),
        best_epoch: state.best_epoch,
        bad_epochs: state.bad_epochs,
    };
    let report = stage2.write_run(model, vs, split, &seg_state, out);
    progress.finish();
    report
}

/// The alignment head's retrieval of the validation and test events' captions, the
/// retrieved captions' classes mapped as generated ones are.
pub(super) fn align_report(
    narrator: &Narrator,
    bank: &CaptionBank,
    data: &Data,
    (batch, size): (&Batcher<'_>, usize),
    encoder: &TextEncoder,
) -> Result<[Option<BankRetrieval>; 2]> {
    let mapper = ClassMapper::new(&data.taxonomy, Some(encoder))?;
    let mut out = [None, None];
    for (slot, events) in out.iter_mut().zip([&data.parts[1], &data.parts[2]]) {
        if events.is_empty() {
            continue;
        }
        let refs: Vec<&CaptionEvent> = events.iter().collect();
        let best = narrator.align_best(&refs, bank, batch, size);
        let mut r = BankRetrieval::of(bank, &refs, &best);
        let captions: Vec<String> = best.iter().map(|&k| bank.text(k).to_owned()).collect();
        r.closed_set = closed_set(&mapper, &data.taxonomy, events, &captions)?;
        *slot = Some(r);
    }
    Ok(out)
}

pub(super) fn write_captions(
    out: &Path,
    timelines: &[Timeline],
    events: &[CaptionEvent],
    captions: &[String],
) -> Result<()> {
    let lines: Vec<CaptionLine> = events
        .iter()
        .zip(captions)
        .map(|(e, c)| {
            let tl = &timelines[e.session];
            let origin = tl.origin_ns as f64 * 1e-9;
            CaptionLine {
                session: tl.session.clone(),
                start: origin + e.start_s,
                end: origin + e.end_s,
                caption: c.clone(),
                references: e.references.clone(),
            }
        })
        .collect();
    narrated_dataset::write_atomic(out.join("captions.jsonl"), &log_bytes(&lines)?)?;
    Ok(())
}
