//! `narrated taxonomy`: show, check and apply the class list and synonym mapping.

use crate::output::Output;
use crate::settings::Settings;
use clap::{Args, Subcommand};
use narrated_dataset::Taxonomy;
use std::path::PathBuf;
use std::process::ExitCode;

/// Show, check and apply the 23-class taxonomy.
///
/// Examples:
///   narrated taxonomy show
///   narrated taxonomy show --toml > my-taxonomy.toml
///   narrated taxonomy check my-taxonomy.toml
///   narrated taxonomy map "picking up the cup" "getting up from the sofa"
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct TaxonomyArgs {
    #[command(subcommand)]
    action: Action,
    /// Taxonomy file (default: the settings file's, else the bundled default).
    #[arg(long, global = true, value_name = "FILE")]
    taxonomy: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum Action {
    /// Print the classes and the synonym table.
    Show {
        /// Print the taxonomy as an editable TOML file instead.
        #[arg(long)]
        toml: bool,
    },
    /// Validate a taxonomy file (exit 1 with the offending field when invalid).
    Check {
        /// The file.
        file: PathBuf,
    },
    /// Map narrations to their action root and class, as annotation and weak labels do.
    Map {
        /// Narration texts.
        #[arg(required = true)]
        texts: Vec<String>,
        /// Print JSON lines instead of a table.
        #[arg(long)]
        json: bool,
    },
}

impl TaxonomyArgs {
    pub fn run(&self, settings: &Settings, out: &Output) -> anyhow::Result<ExitCode> {
        match &self.action {
            Action::Check { file } => {
                let t = Taxonomy::load(file)?;
                out.line(&format!(
                    "{}: valid taxonomy {} ({} classes, {} synonyms, fallback `{}`)",
                    file.display(),
                    t.version(),
                    t.len(),
                    t.synonyms().len(),
                    t.fallback().key
                ))?;
            }
            Action::Show { toml } => {
                let t = settings.taxonomy(self.taxonomy.as_deref())?;
                if *toml {
                    out.line(t.to_toml_string().trim_end())?;
                } else {
                    out.heading(&format!("taxonomy {} — {} classes", t.version(), t.len()))?;
                    for c in t.classes() {
                        let synonyms: Vec<&str> = t
                            .synonyms()
                            .iter()
                            .filter(|(_, k)| **k == c.key)
                            .map(|(w, _)| w.as_str())
                            .collect();
                        out.line(&format!("{:>3}  {:<8} {}", c.id, c.key, c.description))?;
                        if !synonyms.is_empty() {
                            out.line(&format!("               ← {}", synonyms.join(", ")))?;
                        }
                    }
                }
            }
            Action::Map { texts, json } => {
                let t = settings.taxonomy(self.taxonomy.as_deref())?;
                for text in texts {
                    let m = t.map_narration(text);
                    let class = t.class(m.class_id).map_or("?", |c| c.key.as_str());
                    if *json {
                        let value = serde_json::json!({
                            "text": text, "verb": m.verb, "root": m.root, "class_id": m.class_id,
                            "class": class, "needs_review": m.needs_review, "taxonomy_version": t.version(),
                        });
                        out.line(&value.to_string())?;
                    } else {
                        let flag = if m.needs_review {
                            "  (review: no verb matched)"
                        } else {
                            ""
                        };
                        out.line(&format!(
                            "{class:<8} ← {:<10} {text}{flag}",
                            m.verb.as_deref().unwrap_or("-")
                        ))?;
                    }
                }
            }
        }
        Ok(ExitCode::SUCCESS)
    }
}
