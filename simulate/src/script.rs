//! Session scripts: a participant's semi-naturalistic hour as a timeline of activities.
//!
//! The participant moves between hotspots (kitchen counter, table, sofa, exercise mat,
//! shelf) following goal-level stories ("gets a glass of water": walk → reach → pick →
//! pour → drink → place), narrating some of it aloud. Sync gestures (a double clap and a
//! jump) open and close the session, as real recording protocols do.

use crate::activities::{self, Kind, Setting, Style};
use crate::body::{self, Anthropometry, Pose};
use narrated_dataset::rng::SplitMix64;
use std::f64::consts::PI;

/// One activity on the timeline.
#[derive(Clone, Debug)]
pub struct Segment {
    /// The motion program.
    pub kind: Kind,
    /// Start, seconds of session time.
    pub start: f64,
    /// Where and how.
    pub setting: Setting,
    /// A gesturing overlay (local start, local end), e.g. talking while walking.
    pub overlay: Option<(f64, f64)>,
    /// Expert-style paraphrases at object/goal level.
    pub paraphrases: Vec<String>,
    /// Index of the story it belongs to (`None` for sync gestures and idle time).
    pub story: Option<usize>,
}

impl Segment {
    /// End, seconds.
    #[must_use]
    pub fn end(&self) -> f64 {
        self.start + self.setting.duration
    }
}

/// Something the participant says, for the audio track and the transcript truth.
#[derive(Clone, Debug, PartialEq)]
pub struct Utterance {
    /// When speech starts, seconds.
    pub start: f64,
    /// The words.
    pub text: String,
}

/// A story: a goal the participant pursues over several activities.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Story {
    /// Goal-level description.
    pub goal: String,
    /// Start, seconds.
    pub start: f64,
    /// End, seconds.
    pub end: f64,
}

/// A whole session.
#[derive(Clone, Debug)]
pub struct Script {
    /// Activities in time order, back to back.
    pub segments: Vec<Segment>,
    /// Spoken self-narration.
    pub utterances: Vec<Utterance>,
    /// Stories.
    pub stories: Vec<Story>,
    /// Clap contact instants (session seconds).
    pub claps: Vec<f64>,
    /// Jump impact instants (session seconds).
    pub jumps: Vec<f64>,
    /// Length of the session, seconds.
    pub duration: f64,
}

/// Hotspots of the room: name, position, the heading to face when there.
const HOTSPOTS: [(&str, (f64, f64)); 5] = [
    ("kitchen counter", (3.0, 1.5)),
    ("table", (0.5, 2.5)),
    ("sofa", (-2.5, 1.0)),
    ("exercise mat", (-1.5, -2.0)),
    ("shelf", (2.5, -2.0)),
];

struct Builder<'a> {
    rng: SplitMix64,
    style: &'a Style,
    body: &'a Anthropometry,
    t: f64,
    xy: (f64, f64),
    heading: f64,
    seated: bool,
    segments: Vec<Segment>,
    utterances: Vec<Utterance>,
    story: Option<usize>,
}

impl Builder<'_> {
    fn push(&mut self, kind: Kind, duration: f64, paraphrases: Vec<String>) -> &Segment {
        self.push_with(kind, duration, paraphrases, |_| {})
    }

    fn push_with(
        &mut self,
        kind: Kind,
        duration: f64,
        paraphrases: Vec<String>,
        tweak: impl FnOnce(&mut Setting),
    ) -> &Segment {
        let mut setting = Setting {
            start_xy: self.xy,
            heading: self.heading,
            duration,
            seated: self.seated,
            p: self.rng.unit(),
            q: self.rng.unit(),
            turn: 0.0,
        };
        tweak(&mut setting);
        let end = activities::pose(kind, duration, &setting, self.style, self.body.height_m);
        self.xy = end.root_xy;
        self.heading = end.heading;
        self.seated = match kind {
            Kind::SitDown => true,
            Kind::StandUp | Kind::GetUp | Kind::LieDown => false,
            _ => self.seated,
        };
        self.segments.push(Segment {
            kind,
            start: self.t,
            setting,
            overlay: None,
            paraphrases,
            story: self.story,
        });
        self.t += duration;
        &self.segments[self.segments.len() - 1]
    }

    /// Pushes `kind` with paraphrases about `object`.
    fn act(&mut self, kind: Kind, duration: f64, object: &str) -> &Segment {
        let para = paraphrase(&mut self.rng, kind, object);
        self.push(kind, duration, para)
    }

    /// One of `items`, at random.
    fn choose(&mut self, items: &[&'static str]) -> &'static str {
        items[self.rng.below(items.len())]
    }

    fn say(&mut self, text: &str) {
        let start = self.t + self.rng.range(0.2, 0.8);
        if self.utterances.last().is_none_or(|u| start > u.start + 4.0) {
            self.utterances.push(Utterance {
                start,
                text: text.to_owned(),
            });
        }
    }

    fn dur(&mut self, lo: f64, hi: f64) -> f64 {
        (self.rng.range(lo, hi) / self.style.tempo.sqrt()).clamp(1.0, 90.0)
    }

    /// Turns towards and walks to a hotspot (stopping short of it).
    fn go_to(&mut self, spot: usize) {
        let (name, target) = HOTSPOTS[spot];
        let (dx, dy) = (target.0 - self.xy.0, target.1 - self.xy.1);
        let dist = (dx * dx + dy * dy).sqrt();
        if dist < 0.8 {
            return;
        }
        let mut turn = dy.atan2(dx) - self.heading;
        turn = (turn + PI).rem_euclid(2.0 * PI) - PI;
        if turn.abs() > 0.3 {
            let d = 0.7 + turn.abs() / PI * 1.3;
            let para = paraphrase(&mut self.rng, Kind::Turn, name);
            self.push_with(Kind::Turn, d, para, |s| s.turn = turn);
        } else {
            self.heading += turn;
        }
        let speed = activities::walk_speed(self.style, self.body.height_m);
        // The walk's speed factor is drawn inside push; aim with the mean and stop short.
        let p = self.rng.unit();
        let eff = speed * (0.85 + 0.3 * p);
        let d = ((dist - 0.5) / eff + 0.5).max(1.2);
        let gesturing = self.rng.chance(0.2) && d > 4.0;
        let para = if gesturing {
            vec![
                format!("walking to the {name} while talking"),
                format!("heading over to the {name}, gesturing"),
            ]
        } else {
            paraphrase(&mut self.rng, Kind::Walk, name)
        };
        self.push_with(Kind::Walk, d, para, |s| s.p = p);
        if gesturing {
            let n = self.segments.len() - 1;
            let a = self.rng.range(0.5, 0.3 * d);
            let b = (a + self.rng.range(2.5, 0.6 * d)).min(d - 0.5);
            self.segments[n].overlay = Some((a, b));
        }
    }
}

/// Expert paraphrases (2–3) of an activity involving `object`.
#[allow(clippy::too_many_lines)] // one phrase list per activity
fn paraphrase(rng: &mut SplitMix64, kind: Kind, object: &str) -> Vec<String> {
    let o = object;
    let all: Vec<String> = match kind {
        Kind::Stand => vec![
            "standing still".into(),
            "standing and waiting".into(),
            format!("standing by the {o}"),
        ],
        Kind::Walk => vec![
            format!("walking to the {o}"),
            format!("strolling over to the {o}"),
            format!("stepping towards the {o}"),
        ],
        Kind::Run => vec![
            "jogging on the spot".into(),
            "running in place".into(),
            "doing a light jog".into(),
        ],
        Kind::SitDown => vec![
            format!("sitting down on the {o}"),
            format!("taking a seat at the {o}"),
        ],
        Kind::Sit => vec![
            format!("sitting at the {o}"),
            format!("sitting still on the {o}"),
        ],
        Kind::StandUp => vec![
            format!("standing up from the {o}"),
            format!("getting up from the {o}"),
        ],
        Kind::LieDown => vec![
            format!("lying down on the {o}"),
            format!("laying down on the {o}"),
        ],
        Kind::Lie => vec![
            format!("lying on the {o}"),
            format!("resting lying on the {o}"),
        ],
        Kind::GetUp => vec![
            format!("getting up from the {o}"),
            format!("standing up after lying on the {o}"),
        ],
        Kind::Jump => vec![
            "jumping in place".into(),
            "doing a jump".into(),
            "hopping once".into(),
        ],
        Kind::Bend => vec![
            format!("bending down to the {o}"),
            format!("leaning over to the {o}"),
        ],
        Kind::Squat => vec![
            "squatting".into(),
            "doing squats".into(),
            "crouching down and up".into(),
        ],
        Kind::Reach => vec![format!("reaching for {o}"), format!("reaching up to {o}")],
        Kind::Pick => vec![
            format!("picking up {o}"),
            format!("grabbing {o}"),
            format!("taking {o}"),
        ],
        Kind::Place => vec![
            format!("putting {o} down"),
            format!("placing {o} on the surface"),
            format!("setting down {o}"),
        ],
        Kind::Lift => vec![format!("lifting {o}"), format!("raising {o} up")],
        Kind::Carry => vec![
            format!("carrying {o}"),
            format!("walking while carrying {o}"),
        ],
        Kind::Drink => vec![
            format!("drinking from {o}"),
            format!("sipping from {o}"),
            "having a drink".into(),
        ],
        Kind::Eat => vec![
            format!("eating {o}"),
            format!("taking bites of {o}"),
            "having a snack".into(),
        ],
        Kind::Pour => vec![
            format!("pouring water into {o}"),
            format!("filling {o} with water"),
        ],
        Kind::Open => vec![format!("opening {o}"), format!("pulling {o} open")],
        Kind::Clean => vec![
            format!("wiping the {o}"),
            format!("cleaning the {o} with a cloth"),
            format!("washing the {o}"),
        ],
        Kind::Stretch => vec![
            "stretching the arms overhead".into(),
            "warming up with a stretch".into(),
        ],
        Kind::Turn => vec![
            format!("turning towards the {o}"),
            format!("turning around to face the {o}"),
        ],
        Kind::Gesture => vec![
            "gesturing while talking".into(),
            "waving a hand".into(),
            "talking with the hands".into(),
        ],
        Kind::Adjust => vec![format!("adjusting {o}"), format!("fixing {o}")],
        Kind::Clap => vec![
            "clapping twice for synchronization".into(),
            "double clap".into(),
        ],
        Kind::Type => vec![format!("typing on {o}"), format!("working on {o}")],
        Kind::Read => vec![format!("reading {o}"), format!("looking through {o}")],
    };
    let n = 2 + usize::from(all.len() > 2 && rng.chance(0.5));
    let start = rng.below(all.len());
    (0..n.min(all.len()))
        .map(|i| all[(start + i) % all.len()].clone())
        .collect()
}

fn sync_block(b: &mut Builder<'_>, claps: &mut Vec<f64>, jumps: &mut Vec<f64>) {
    b.story = None;
    b.push(
        Kind::Stand,
        2.5,
        vec!["standing still".into(), "standing for the sync".into()],
    );
    let clap = b.act(Kind::Clap, 2.2, "");
    let (start, d) = (clap.start, clap.setting.duration);
    claps.extend(activities::clap_times(d).map(|c| start + c));
    b.push(
        Kind::Stand,
        1.5,
        vec!["standing still".into(), "pausing".into()],
    );
    let jump = b.push(
        Kind::Jump,
        2.4,
        vec!["jumping for synchronization".into(), "a sync jump".into()],
    );
    jumps.push(jump.start + activities::jump_impact(&jump.setting));
    b.push(
        Kind::Stand,
        2.0,
        vec!["standing still".into(), "standing after the jump".into()],
    );
}

/// Generates a session of about `minutes` minutes.
#[must_use]
#[allow(clippy::too_many_lines)] // the story catalogue reads best in one place
pub fn generate(seed: u64, style: &Style, body: &Anthropometry, minutes: f64) -> Script {
    let mut b = Builder {
        rng: SplitMix64::new(seed),
        style,
        body,
        t: 0.0,
        xy: (0.0, 0.0),
        heading: 0.0,
        seated: false,
        segments: Vec::new(),
        utterances: Vec::new(),
        story: None,
    };
    let (mut claps, mut jumps) = (Vec::new(), Vec::new());
    let mut stories: Vec<Story> = Vec::new();
    sync_block(&mut b, &mut claps, &mut jumps);
    let budget = (minutes * 60.0 - 12.0).max(b.t + 5.0);
    let mut last_story = usize::MAX;
    while b.t < budget - 20.0 || stories.is_empty() && minutes * 60.0 > 60.0 {
        let mut which = b.rng.below(7);
        if which == last_story {
            which = (which + 1) % 7;
        }
        last_story = which;
        let start = b.t;
        b.story = Some(stories.len());
        let goal = match which {
            0 => {
                let cup = b.choose(&["a glass", "a cup", "the mug"]);
                let line = b.choose(&[
                    "now I'm getting a glass of water",
                    "I'm going to get some water",
                    "time for a drink of water",
                ]);
                b.say(line);
                b.go_to(0);
                let d = b.dur(1.5, 3.0);
                b.act(Kind::Reach, d, &format!("{cup} in the cupboard"));
                let d = b.dur(1.5, 3.0);
                b.act(Kind::Pick, d, &format!("{cup} from the counter"));
                b.say("okay, pouring some water");
                let d = b.dur(3.0, 6.0);
                b.act(Kind::Pour, d, cup);
                let d = b.dur(2.5, 6.0);
                b.act(Kind::Drink, d, cup);
                let d = b.dur(1.5, 3.0);
                b.act(Kind::Place, d, &format!("{cup} on the counter"));
                "getting a glass of water"
            }
            1 => {
                let line = b.choose(&[
                    "time for a snack",
                    "I'm going to eat something at the table",
                ]);
                b.say(line);
                b.go_to(1);
                b.act(Kind::SitDown, 2.0, "table");
                let d = b.dur(10.0, 40.0);
                b.act(Kind::Eat, d, "an apple");
                let d = b.dur(2.5, 5.0);
                b.act(Kind::Drink, d, "a glass");
                b.act(Kind::StandUp, 2.0, "table");
                "having a snack at the table"
            }
            2 => {
                let line = b.choose(&[
                    "I'm going to lie down for a bit",
                    "now I'm relaxing on the sofa",
                ]);
                b.say(line);
                b.go_to(2);
                b.act(Kind::SitDown, 2.0, "sofa");
                let d = b.dur(10.0, 40.0);
                b.act(Kind::Read, d, "a book");
                b.act(Kind::LieDown, 3.0, "sofa");
                let d = b.dur(20.0, 90.0);
                b.act(Kind::Lie, d, "sofa");
                b.act(Kind::GetUp, 3.0, "sofa");
                "relaxing on the sofa"
            }
            3 => {
                let line = b.choose(&["let's do some exercise", "now a little workout on the mat"]);
                b.say(line);
                b.go_to(3);
                let d = b.dur(8.0, 25.0);
                b.act(Kind::Stretch, d, "");
                let d = b.dur(6.0, 15.0);
                b.act(Kind::Squat, d, "");
                b.act(Kind::Jump, 2.4, "");
                b.say("and now a quick jog");
                let d = b.dur(6.0, 20.0);
                b.act(Kind::Run, d, "");
                let d = b.dur(2.0, 6.0);
                b.act(Kind::Stand, d, "exercise mat");
                "exercising on the mat"
            }
            4 => {
                let line = b.choose(&[
                    "I'll put this book back on the shelf",
                    "tidying up the shelf",
                ]);
                b.say(line);
                b.go_to(4);
                let d = b.dur(1.5, 3.0);
                b.act(Kind::Reach, d, "a box on the top shelf");
                let d = b.dur(2.0, 4.0);
                b.act(Kind::Lift, d, "the box");
                // Carry it to the table.
                let before = b.segments.len();
                b.go_to(1);
                for seg in &mut b.segments[before..] {
                    if seg.kind == Kind::Walk {
                        seg.kind = Kind::Carry;
                        seg.paraphrases = paraphrase(
                            &mut SplitMix64::new(seg.start.to_bits()),
                            Kind::Carry,
                            "a box to the table",
                        );
                        seg.overlay = None;
                    }
                }
                let d = b.dur(1.5, 3.0);
                b.act(Kind::Place, d, "the box on the table");
                let d = b.dur(1.5, 3.0);
                b.act(Kind::Open, d, "the box");
                let d = b.dur(2.0, 6.0);
                b.act(Kind::Adjust, d, "the glasses");
                "tidying the shelf"
            }
            5 => {
                let line = b.choose(&["now I'm cleaning the counter", "the kitchen needs a wipe"]);
                b.say(line);
                b.go_to(0);
                let d = b.dur(1.5, 3.0);
                b.act(Kind::Open, d, "the cupboard door");
                let d = b.dur(1.5, 3.0);
                b.act(Kind::Pick, d, "a cloth");
                let d = b.dur(8.0, 30.0);
                b.act(Kind::Clean, d, "kitchen counter");
                let d = b.dur(2.0, 4.0);
                b.act(Kind::Bend, d, "floor");
                let d = b.dur(1.5, 3.0);
                b.act(Kind::Place, d, "the cloth");
                "cleaning the kitchen"
            }
            _ => {
                let line = b.choose(&["let me check my laptop", "I have to answer an email"]);
                b.say(line);
                b.go_to(1);
                b.act(Kind::SitDown, 2.0, "table");
                let d = b.dur(10.0, 60.0);
                b.act(Kind::Type, d, "a laptop");
                let d = b.dur(5.0, 30.0);
                b.act(Kind::Read, d, "the screen");
                b.act(Kind::StandUp, 2.0, "table");
                let d = b.dur(4.0, 15.0);
                b.say("oh, a phone call");
                b.act(Kind::Gesture, d, "");
                "working on the laptop"
            }
        };
        stories.push(Story {
            goal: goal.to_owned(),
            start,
            end: b.t,
        });
        if b.rng.chance(0.5) {
            b.story = None;
            let d = b.dur(2.0, 10.0);
            b.push(
                Kind::Stand,
                d,
                vec!["standing still".into(), "pausing for a moment".into()],
            );
        }
    }
    // Face the camera area for the closing sync gestures.
    b.story = None;
    sync_block(&mut b, &mut claps, &mut jumps);
    let duration = b.t;
    Script {
        segments: b.segments,
        utterances: b.utterances,
        stories,
        claps,
        jumps,
        duration,
    }
}

/// Length of the smooth transition into each activity, seconds.
const BLEND: f64 = 0.5;

impl Script {
    /// The segment active at `t`.
    #[must_use]
    pub fn segment_at(&self, t: f64) -> usize {
        self.segments
            .partition_point(|s| s.start <= t)
            .saturating_sub(1)
    }

    /// The body pose at session time `t` (clamped to the session), with smooth
    /// transitions between activities and gesturing overlays.
    #[must_use]
    pub fn pose_at(&self, t: f64, style: &Style, body: &Anthropometry) -> Pose {
        let t = t.clamp(0.0, self.duration);
        let i = self.segment_at(t);
        let seg = &self.segments[i];
        let u = t - seg.start;
        let h = body.height_m;
        let mut pose = activities::pose(seg.kind, u, &seg.setting, style, h);
        if let Some((a, b)) = seg.overlay
            && u > a
            && u < b
        {
            let mut g = pose;
            activities::gesture_arms(&mut g, u - a, b - a, style);
            let dom = style.dominant;
            pose.shoulder_flex[dom] = g.shoulder_flex[dom];
            pose.shoulder_abd[dom] = g.shoulder_abd[dom];
            pose.elbow[dom] = g.elbow[dom];
            pose.forearm_twist[dom] = g.forearm_twist[dom];
        }
        if i > 0 && u < BLEND {
            let prev = &self.segments[i - 1];
            let end = activities::pose(prev.kind, prev.setting.duration, &prev.setting, style, h);
            let w = u / BLEND;
            pose = body::blend(&end, &pose, w * w * (3.0 - 2.0 * w));
        }
        pose
    }
}
