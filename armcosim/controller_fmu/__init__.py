"""Controller side: design (synthesis and analysis), discrete control laws, and the controller FMU."""
