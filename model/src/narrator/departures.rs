//! How a model's captions stand to the nearest training caption's on the same events
//! ([`super::memory`]'s nearest-neighbour captioner): how often the model says that
//! caption word for word, and, where it says something else, whether its caption's class
//! or the nearest caption's is the expert's more often.
//!
//! **Why.** With recalled captions in the prompt the model's captions are mostly one of
//! them, and every recall run trailed the nearest-neighbour captioner in Macro-F1
//! (`docs/notes/experiments.md`). Whether the model adds anything is then a question
//! about its departures from the first recalled caption: a model that reads the sensors
//! departs where the nearest caption is wrong and is right more often than it there.

use super::classes::ClassMapper;
use super::events::CaptionEvent;
use super::score::classes_of;
use crate::Result;
use narrated_dataset::Taxonomy;
use serde::{Deserialize, Serialize};

/// The model's captions against the nearest training captions of the same events.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Departures {
    /// Share of the events whose caption is the nearest training caption, word for word.
    pub copied: f64,
    /// Events with an expert class whose caption is another.
    pub events: usize,
    /// Of those, the share whose caption maps to the expert's class.
    pub accuracy: f64,
    /// Of the same events, the share whose nearest caption does.
    pub nearest_accuracy: f64,
}

/// [`Departures`] of `captions` from `nearest`, both of `events`.
///
/// # Errors
/// Mapping a caption to its class (the sentence encoder).
pub fn measure(
    mapper: &ClassMapper<'_>,
    taxonomy: &Taxonomy,
    events: &[CaptionEvent],
    captions: &[String],
    nearest: &[String],
) -> Result<Departures> {
    let copied = captions.iter().zip(nearest).filter(|(c, n)| c == n).count();
    let (mut departed, mut said, mut near) = (Vec::new(), Vec::new(), Vec::new());
    for ((e, c), n) in events.iter().zip(captions).zip(nearest) {
        if c != n {
            departed.push(e.clone());
            said.push(c.clone());
            near.push(n.clone());
        }
    }
    let (truth, pred, _) = classes_of(mapper, taxonomy, &departed, &said)?;
    let (_, pred_near, _) = classes_of(mapper, taxonomy, &departed, &near)?;
    let share = |p: &[u16]| {
        let hits = truth.iter().zip(p).filter(|(t, p)| t == p).count();
        if truth.is_empty() {
            0.0
        } else {
            hits as f64 / truth.len() as f64
        }
    };
    Ok(Departures {
        copied: if captions.is_empty() {
            0.0
        } else {
            copied as f64 / captions.len() as f64
        },
        events: truth.len(),
        accuracy: share(&pred),
        nearest_accuracy: share(&pred_near),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::narrator::events::class_event as event;

    #[test]
    fn copies_are_counted_and_departures_scored_against_the_nearest_caption() {
        let taxonomy = Taxonomy::default_v1();
        let mapper = ClassMapper::new(&taxonomy, None).unwrap();
        let events = [event("walk"), event("sit"), event("walk")];
        let captions =
            ["walking to the door", "walking to the sofa", "sitting down"].map(String::from);
        let nearest = [
            "walking to the door",
            "sitting down on the sofa",
            "walking away",
        ]
        .map(String::from);
        let d = measure(&mapper, &taxonomy, &events, &captions, &nearest).unwrap();
        assert!((d.copied - 1.0 / 3.0).abs() < 1e-12);
        // Two departures, both wrong where the nearest caption was right.
        assert_eq!(d.events, 2);
        assert!((d.accuracy - 0.0).abs() < 1e-12, "{d:?}");
        assert!((d.nearest_accuracy - 1.0).abs() < 1e-12, "{d:?}");
    }
}
