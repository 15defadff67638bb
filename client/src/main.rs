//! `genu`: the command-line client of the genu daemon (docs/cli.md). One file per verb under
//! `command/`; this file only parses arguments and reports errors.

mod cli;
mod command;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let result = match args.command {
        cli::Command::Demo(a) => command::demo::run(a),
        cli::Command::Replay(a) => command::replay::run(a),
        cli::Command::Track(a) => command::track::run(a),
        cli::Command::Record(a) => command::record::run(a),
        cli::Command::Feedback(a) => command::feedback::run(a),
        cli::Command::Screen(a) => command::screen::run(a),
        cli::Command::Report(a) => command::report::run(a),
        cli::Command::Status(a) => command::status::run(a),
        cli::Command::Schema(a) => command::schema::run(a),
        cli::Command::Lsl(a) => command::lsl::run(a),
        cli::Command::Analyze(a) => command::analyze::run(a),
        cli::Command::Radiograph(a) => command::radiograph::run(a),
        cli::Command::Validate(a) => command::validate::run(a),
        cli::Command::Bench(cli::BenchCommand::Qp(a)) => command::bench::run(a),
        cli::Command::Bench(cli::BenchCommand::Ipc(a)) => command::bench_ipc::run(a),
        cli::Command::Bench(cli::BenchCommand::Load(a)) => command::bench_load::run(a),
        cli::Command::Bench(cli::BenchCommand::Delay(a)) => command::bench_delay::run(a),
        cli::Command::Bench(cli::BenchCommand::IpcSubscriber(a)) => {
            command::bench_ipc::run_subscriber(a)
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // A closed pipe (`genu record ... | head`) is not an error worth a message, and
            // SIGINT or SIGTERM during a wait is the stop that was asked for.
            let broken_pipe = e
                .downcast_ref::<std::io::Error>()
                .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe);
            let interrupted = e.chain().any(|c| {
                matches!(
                    c.downcast_ref::<genu_schemas::ports::IpcError>(),
                    Some(genu_schemas::ports::IpcError::Interrupted)
                )
            });
            if broken_pipe || interrupted {
                return ExitCode::SUCCESS;
            }
            eprintln!("genu: {}", genu_daemon::error_line::error_line(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}
