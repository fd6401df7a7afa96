"""The REST API: uploads become job records, records and artifacts are served.

`g4splat.api.app.create_app(settings)` builds the application; `g4splat serve` runs it.
"""
