from sim.app import cli

if __name__ == "__main__":  # not when a spawned worker process re-imports the main module
    cli()
