"""The table of bad inputs and faults tried on the command line, each with
its expected result; tests/test_bad_inputs.py runs all of them.

Each row: ``(id, argv, exit code, pattern)``.  The pattern is a regular
expression that the single line on stderr must match; the rule for every
row is one line on stderr, no traceback, and the exit code given (2 for a
bad input refused before any work, 1 for a run that failed part-way).

``{out}`` in argv is replaced by a fresh folder, ``{file}`` by an existing
regular file, ``{bad_utf8}`` by a vehicle file that is not UTF-8,
``{truncated_fmu_dir}`` by a folder of FMUs one of which is truncated,
``{huge_ssp}`` by an SSP whose experiment ends at 1e308 s, ``{broken_ssp}``
by one whose SystemStructure.ssd is cut short, ``{tiny_inertia}``
by the shipped data set with every inertia 1e-12 kg m^2 (allowed by the
schema, ill-conditioned), ``{fmu_dir}`` by
the session's folder of freshly built FMUs (rows whose check reads an
FMU's own parameter ranges; the others must fail before any FMU is built
or read from the cache).

The id suffix ``@argparse`` marks the rows of argparse's
own errors (unknown option): they need the top-level parser to be an
:class:`orchestrator.commands.ShortArgumentParser`.
"""

#: Rows of (id, argv, exit code, stderr pattern).
BAD_INPUTS = [
    # ---------------------------------------------------------------- run
    ("run-stop-time-huge", ["run", "--stop-time", "1e308", "--out", "{out}"], 2,
     r"--stop-time.*(steps|memory|allowed)"),
    ("run-step-tiny", ["run", "--step", "1e-300", "--out", "{out}"], 2,
     r"--step.*(steps|allowed)"),
    ("run-stop-time-1e6", ["run", "--stop-time", "1e6", "--out", "{out}"], 2,
     r"--stop-time.*(steps|memory|allowed)"),
    ("run-monolithic-stop-time-1e6", ["run", "--monolithic", "--stop-time", "1e6",
                                      "--out", "{out}"], 2,
     r"--stop-time.*(steps|memory|allowed)"),
    ("run-speed-huge", ["run", "--speed-kmh", "1e6", "--out", "{out}"], 2,
     r"--speed-kmh.*allowed"),
    ("run-unbalance-huge", ["run", "--unbalance-g", "20000", "--fmu-dir", "{fmu_dir}",
                            "--out", "{out}"], 2,
     r"--unbalance-g 20000 is out of range: allowed 0 \.\. 10000 g \(Tire\.fmu"),
    ("run-step-memory", ["run", "--stop-time", "30000", "--out", "{out}"], 2,
     r"--stop-time 30000 at --step 0\.001 .* GB of memory: allowed at most 4 GB"),
    ("run-speed-negative", ["run", "--speed-kmh", "-1", "--out", "{out}"], 2,
     r"--speed-kmh.*allowed"),
    ("run-out-is-a-file", ["run", "--stop-time", "0.1", "--out", "{file}"], 2,
     r"--out.*(not a directory|is a file|exists)"),
    ("run-system-huge-stop-time", ["run", "--system", "{huge_ssp}", "--out", "{out}"], 2,
     r"huge\.ssp stopTime 1e\+308 .*steps: allowed at most"),
    ("run-system-broken-ssd", ["run", "--system", "{broken_ssp}", "--out", "{out}"], 2,
     r"--system .*broken\.ssp: .*broken\.ssp!SystemStructure\.ssd: not a valid SSD XML"),
    ("validate-broken-ssd", ["validate", "{broken_ssp}"], 2,
     r"^shimmy: error: .*broken\.ssp!SystemStructure\.ssd: not a valid SSD XML"),
    ("run-truncated-fmu", ["run", "--stop-time", "0.1", "--fmu-dir", "{truncated_fmu_dir}",
                           "--out", "{out}"], 2,
     r"\.fmu.*(zip|truncated|corrupt|not an FMU)"),
    ("run-vehicle-not-utf8", ["run", "--vehicle", "{bad_utf8}", "--out", "{out}"], 2,
     r"bad_utf8\.toml.*(UTF-8|utf-8)"),
    ("run-unknown-option@argparse", ["run", "--bogus"], 2,
     r"^shimmy run: error: unrecognized arguments: --bogus; see shimmy run --help$"),
    ("run-bad-number@argparse", ["run", "--stop-time", "abc"], 2,
     r"^shimmy run: error: argument --stop-time: 'abc' is not a number; see shimmy run --help$"),
    ("unknown-command@argparse", ["bogus"], 2,
     r"^shimmy: error: argument COMMAND: invalid choice: 'bogus'.*; see shimmy --help$"),
    # ----------------------------------------------------------- analyses
    ("modes-tiny-inertia", ["modes", "--vehicle", "{tiny_inertia}", "--count", "0"], 2,
     r"tiny_inertia\.toml: mode \d+ \(.*\) has damping ratio -[\d.]+ on a passive system"),
    ("transfer-points-huge", ["transfer", "--speed-kmh", "100", "--points", "100000000"], 2,
     r"--points.*allowed"),
    ("transfer-speed-huge", ["transfer", "--speed-kmh", "1e308"], 2,
     r"--speed-kmh.*allowed"),
    ("transfer-fmax-huge", ["transfer", "--fmax", "1e308"], 2, r"--fmax.*allowed"),
    ("stability-speeds-huge", ["stability", "--speeds", "1e308"], 2,
     r"--speeds.*allowed"),
    ("stability-range-huge", ["stability", "--speeds", "10:1e308:5"], 2,
     r"--speeds.*allowed"),
    ("spmd-fx-huge", ["spmd", "--fx", "1e308"], 2, r"--fx.*allowed"),
    ("spmd-fx-1e50", ["spmd", "--fx", "1e50"], 2, r"--fx.*allowed"),
    ("spmd-fx-1e20", ["spmd", "--fx", "1e20"], 2, r"--fx.*allowed"),
    ("spmd-mz-huge", ["spmd", "--mz", "1e6"], 2, r"--mz.*allowed.*N m"),
    ("spmd-travel-huge", ["spmd", "--travel-mm", "1000"], 2, r"--travel-mm.*allowed.*mm"),
    # ------------------------------------------------------------ studies
    ("taguchi-confirm-time-huge", ["taguchi", "--response", "cosim", "--confirm-time",
                                   "1e308", "--out", "{out}"], 2,
     r"--confirm-time.*allowed"),
    ("taguchi-agreement-time-huge", ["taguchi", "--agreement-time", "1e308",
                                     "--out", "{out}"], 2,
     r"--agreement-time.*allowed"),
    ("runup-mass-out-of-range", ["runup", "--masses", "0,20000", "--fmu-dir", "{fmu_dir}",
                                 "--out", "{out}"], 2,
     r"--masses.*20000.*allowed"),
    ("runup-out-is-a-file", ["runup", "--out", "{file}"], 2,
     r"--out.*not a directory"),
    ("runup-v-end-huge", ["runup", "--v-end", "1e6", "--out", "{out}"], 2,
     r"--v-end.*allowed"),
    ("taguchi-out-is-a-file", ["taguchi", "--out", "{file}"], 2, r"--out.*not a directory"),
    ("taguchi-stop-time-huge", ["taguchi", "--response", "cosim", "--stop-time", "1e308",
                                "--out", "{out}"], 2, r"--stop-time.*allowed"),
    ("taguchi-workers-zero", ["taguchi", "--workers", "0", "--out", "{out}"], 2,
     r"--workers.*allowed"),
    ("stability-workers-zero", ["stability", "--workers", "0"], 2, r"--workers.*allowed"),
]
