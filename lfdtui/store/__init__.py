"""The session store: how a session of the study is kept.

The session log (`log`: its format, names and header; `log_writer`, `log_reader`,
`log_check`), its hash chain (`chain`) and locks (`oslock`, `lock`), the sessions folder's
trust (`folder_trust`) and location (`locations`), the condition-assignment ledger
(`ledger`), the participant links (`links`), the integrity checks of a folder (`integrity`),
what each session is doing (`progress`) and the `Session` that runs the study's engine and
writes all of it (`session`). Files are read through `safefile` and their records checked
with `fields`.

The store uses the protocol (`lfdtui.study`); the protocol never imports the store
(pyproject.toml's import-linter contracts).
"""
