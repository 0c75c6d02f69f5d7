"""Drawing, with no knowledge of the report: stick-skeleton renders (`poses`), matplotlib plots (`plots`) and a
model's layer diagram (`diagram`)."""
