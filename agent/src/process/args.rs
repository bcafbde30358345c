//! The spawn line of a robot process: `--board PATH --index J --domain TAG [--law SPEC]`.

use std::path::PathBuf;

/// What a robot process is started with (everything else is on the board).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotArgs {
    pub board: PathBuf,
    pub index: usize,
    pub domain: String,
    /// The run's follower law (`--law "saturated a_max=2.5"`; absent: the reference law).
    pub law: crate::law::LawSpec,
}

impl RobotArgs {
    /// Parse `--board PATH --index J --domain TAG` (the orchestrator's spawn line).
    pub fn parse(args: &[String]) -> Result<RobotArgs, String> {
        let mut board = None;
        let mut index = None;
        let mut domain = None;
        let mut law = crate::law::LawSpec::reference();
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let mut value = || it.next().cloned().ok_or_else(|| format!("{a} needs a value"));
            match a.as_str() {
                "--board" => board = Some(PathBuf::from(value()?)),
                "--index" => index = Some(value()?.parse::<usize>().map_err(|e| format!("--index: {e}"))?),
                "--domain" => domain = Some(value()?),
                "--law" => law = crate::law::LawSpec::parse(&value()?).map_err(|e| format!("--law: {e}"))?,
                other => return Err(format!("unexpected argument `{other}`")),
            }
        }
        Ok(RobotArgs {
            board: board.ok_or("missing --board")?,
            index: index.ok_or("missing --index")?,
            domain: domain.ok_or("missing --domain")?,
            law,
        })
    }

    pub fn to_args(&self) -> Vec<String> {
        vec![
            "--board".into(),
            self.board.display().to_string(),
            "--index".into(),
            self.index.to_string(),
            "--domain".into(),
            self.domain.clone(),
            "--law".into(),
            self.law.to_text(),
        ]
    }
}
