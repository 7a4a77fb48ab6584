/* STM32F407VG (STM32F4DISCOVERY) and the other F407/F417 parts with 1 MiB
   of flash: flash at 0x0800_0000; SRAM1 and SRAM2, 128 KiB in one run,
   at 0x2000_0000 (the 64 KiB of CCM RAM at 0x1000_0000 are not used). */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
