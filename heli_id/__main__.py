from heli_id.cli import main

main()
