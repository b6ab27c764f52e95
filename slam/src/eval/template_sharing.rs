//! Template sharing (RadarSLAM Fig. 7): how many experiences use each local-view template. Templates
//! linked to a single experience are distinctive; shared ones are either revisits or perceptual aliases.

use serde::{Deserialize, Serialize};

use super::{input_error, EvalError};
use crate::ids::ViewId;

/// Sharing statistics (JSON keys = field names).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TemplateSharing {
    /// Templates considered (`template_count`).
    pub templates: usize,
    /// Experiences considered.
    pub experiences: usize,
    /// Experiences linked to each template, indexed by template id.
    pub experiences_per_template: Vec<usize>,
    /// `histogram[k]` = number of templates linked to exactly `k` experiences (Fig. 7B); `histogram[0]`
    /// counts templates no experience uses.
    pub histogram: Vec<usize>,
    /// Share of the used templates that exactly one experience uses (RadarSLAM reports 80 %);
    /// `null` when no template is used.
    pub single_experience_share: Option<f64>,
}

impl TemplateSharing {
    /// For each experience, how many *other* experiences share its template (the colour of Fig. 7A).
    pub fn others_sharing(&self, experience_templates: &[ViewId]) -> Vec<usize> {
        experience_templates
            .iter()
            .map(|&t| {
                self.experiences_per_template
                    .get(t.index())
                    .map_or(0, |n| n.saturating_sub(1))
            })
            .collect()
    }
}

/// Sharing statistics from the template id of each experience (`experience_templates[e]`), with
/// `template_count` templates in all (ids `0..template_count`).
pub fn template_sharing(
    experience_templates: &[ViewId],
    template_count: usize,
) -> Result<TemplateSharing, EvalError> {
    let mut per_template = vec![0usize; template_count];
    for (e, &t) in experience_templates.iter().enumerate() {
        let slot = per_template.get_mut(t.index()).ok_or_else(|| {
            input_error(
                format!("experience_templates[{e}]"),
                format!("template id {t} is out of range (there are {template_count} templates)"),
            )
        })?;
        *slot += 1;
    }
    let max = per_template.iter().copied().max().unwrap_or(0);
    let mut histogram = vec![0usize; max + 1];
    for &n in &per_template {
        histogram[n] += 1;
    }
    let used = template_count - histogram[0];
    let single = histogram.get(1).copied().unwrap_or(0);
    Ok(TemplateSharing {
        templates: template_count,
        experiences: experience_templates.len(),
        experiences_per_template: per_template,
        histogram,
        single_experience_share: (used > 0).then(|| single as f64 / used as f64),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_of_a_hand_made_map() {
        // 8 experiences over 6 templates: template 0 ×1, 1 ×3, 2 ×1, 3 ×0, 4 ×2, 5 ×1.
        let exp = [0, 1, 1, 2, 4, 1, 4, 5].map(ViewId::new);
        let s = template_sharing(&exp, 6).expect("stats");
        assert_eq!(s.experiences_per_template, [1, 3, 1, 0, 2, 1]);
        assert_eq!(s.histogram, [1, 3, 1, 1]);
        // Used templates: 5; single-experience: 3 → 0.6.
        assert_eq!(s.single_experience_share, Some(0.6));
        assert_eq!(s.others_sharing(&exp), [0, 2, 2, 0, 1, 2, 1, 0]);
        let msg = template_sharing(&[ViewId::new(0), ViewId::new(7)], 6).expect_err("range").to_string();
        assert!(
            msg.contains("experience_templates[1]") && msg.contains("7"),
            "{msg}"
        );
        assert_eq!(
            template_sharing(&[], 0)
                .expect("empty")
                .single_experience_share,
            None
        );
    }
}
