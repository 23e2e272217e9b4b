//! The benchmark's metrics, each defined once (paper Section 4.1 and Appendix A).
//!
//! | group | module | reference semantics |
//! |---|---|---|
//! | tIoU | [`tiou`] | ActivityNet `segment_iou` |
//! | Recall@τ, AP@τ, mAP, boundary error | [`detection`] | ActivityNet `eval_detection.py` |
//! | one-to-one matching for semantic metrics | [`matching`] | `scipy.optimize.linear_sum_assignment` |
//! | BERTScore | [`bertscore`] | the `bert_score` package (greedy matching, max over references) |
//! | Hit@K, MRR, nDCG@K | [`retrieval`] | paper Appendix A.2 |
//! | Accuracy, Macro-F1, held-out, confusion | [`classification`] | scikit-learn `zero_division=0` |
//! | time ℓ1, spectral ℓ1, JS divergence | [`representation`] | `scipy.spatial.distance.jensenshannon`² |
//! | timeline QA | [`qa`] | paper Appendix A.5 |
//! | mean ± std, bootstrap CI | [`uncertainty`] | numpy `std`, percentile bootstrap |

pub mod bertscore;
pub mod classification;
pub mod detection;
pub mod matching;
pub mod qa;
pub mod representation;
pub mod retrieval;
pub mod tiou;
pub mod uncertainty;
