//! `controller run`: the Zenoh controller node, a thin shell around [`footfall::wpg::Wpg`].

/// Arguments of `controller run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub zenoh: footfall_link::ZenohArgs,
}

pub fn run(_args: RunArgs) -> Result<(), String> {
    Err("the controller node is not built yet".into())
}
