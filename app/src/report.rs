//! Error reporting for the command line: scene errors as miette diagnostics
//! pointing at the TOML span, numerical failures as plain messages.

use miette::{Diagnostic, NamedSource, SourceSpan};
use spall_solver::SceneIssue;
use spall_solver::error::{QUOTE_MAX, clip, clip_words};

/// A scene problem with its place in the file.
#[derive(Debug)]
pub struct SceneDiagnostic {
    message: String,
    src: NamedSource<String>,
    span: Option<SourceSpan>,
    label: String,
}

impl std::error::Error for SceneDiagnostic {}

impl std::fmt::Display for SceneDiagnostic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.message)
    }
}

impl Diagnostic for SceneDiagnostic {
    fn source_code(&self) -> Option<&dyn miette::SourceCode> {
        self.span.map(|_| &self.src as &dyn miette::SourceCode)
    }
    fn labels(&self) -> Option<Box<dyn Iterator<Item = miette::LabeledSpan> + '_>> {
        let span = self.span?;
        Some(Box::new(std::iter::once(
            miette::LabeledSpan::new_with_span(Some(self.label.clone()), span),
        )))
    }
    fn code<'a>(&'a self) -> Option<Box<dyn std::fmt::Display + 'a>> {
        Some(Box::new("spall::scene"))
    }
}

/// Print a scene issue for `file` (whose text is `text`) to stderr.
pub fn scene_error(file: &str, text: &str, issue: &SceneIssue) {
    crate::say!("{}", scene_error_text(file, text, issue));
}

/// A scene issue for `file` rendered as a diagnostic pointing at the TOML.
pub fn scene_error_text(file: &str, text: &str, issue: &SceneIssue) -> String {
    let key = if issue.key.is_empty() {
        String::new()
    } else {
        format!(" key `{}`:", clip(&issue.key, QUOTE_MAX))
    };
    let from = issue
        .from_override
        .as_ref()
        .map(|o| format!(" (from --set {})", clip(o, QUOTE_MAX)))
        .unwrap_or_default();
    let reason = clip_words(&issue.reason, QUOTE_MAX);
    let message = format!("{file}:{key} {reason}{from}");
    // The snippet only where its lines are short enough to read: a 100 KB
    // line is not printed back.
    let span = issue
        .span
        .filter(|&(a, b)| {
            let start = text[..a.min(text.len())].rfind('\n').map_or(0, |k| k + 1);
            let end = text[b.min(text.len())..]
                .find('\n')
                .map_or(text.len(), |k| b + k);
            text[start..end].lines().all(|l| l.len() <= 2 * QUOTE_MAX)
        })
        .map(|(a, b)| SourceSpan::new(a.into(), b.saturating_sub(a)));
    let d = SceneDiagnostic {
        message,
        src: NamedSource::new(file, text.to_string()),
        span,
        label: reason,
    };
    format!("{:?}", miette::Report::new(d))
}
