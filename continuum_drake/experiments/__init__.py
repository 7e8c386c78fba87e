"""The dissertation's runs on the library: configurations, operator intents, studies and the
metrics they report. The library (``continuum_drake`` outside this package) never imports it;
``diagrams/`` scripts call it, plot and write."""
