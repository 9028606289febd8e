"""The terminal app (Textual): a view over the study engine, keyboard only.

Layout: `app` (the App and its `ReplayApp`, `run_app`, `replay_in_app`), `screens/` (the one
`StudyScreen`, one step view per kind of engine step, each with its key table, the dialogs),
`widgets/` (the grid drawn line by line, plain-text helpers), `app.tcss` (layout), `keys`
(the key names and how hints write them) and `pilot` (driving the real app by keys:
`replay_through_app`, `drive_with_teacher`, `bench_app`). A view sees the app only as a
`screens.base.ViewHost`; the glyphs and colours are `lfdtui.glyphs`.

Keys a participant uses: arrows (WASD and hjkl too), letters, digits, Enter and Space.
Everywhere: ``?`` help for the screen, ctrl+q / ctrl+c quit (asks first; the session stays
resumable), ctrl+e experimenter controls (pause, abort with a reason). Escape only closes a
dialog. The app adds no study logic: every key that matters becomes one engine event
through `LfdApp.submit`.
"""
